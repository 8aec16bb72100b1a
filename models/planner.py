"""Goal-conditioned parameter search: the learned model's predicted outcome against a keyframe.

Lifecycle of one plan (:func:`plan`): the caller builds a :class:`PlanningProblem` (the
skill's primitive, decision context and parameter space, the scene as particles and the
goal as particles); an optimiser (:mod:`models.optimisers`) proposes normalised parameter
batches; each batch becomes key poses through the primitive's own batched function, is
rolled through the dynamics model (:mod:`models.batched_rollout`) and scored by
:func:`candidate_costs`. The best candidate is returned with its predicted outcome.

Cost of a candidate (m^2): the mean squared distance of each goal-pose object's particles
to their goal (known correspondence), averaged over those objects; plus
``INSIDE_WEIGHT`` x the mean squared distance by which the particles of objects that must
stay in the shelf lie outside its inner volume; plus ``UPRIGHT_WEIGHT_M2`` x (1 - cos tilt)
for objects with a stay-upright goal; plus ``COLLISION_WEIGHT_M2`` x the fraction of the
gripper's particles that lie inside an object or fixture box at the primitive's approach
poses (:attr:`skills.primitive.Primitive.free_motion_poses`). NB: the dynamics model was
trained on motions the arm really made; a gripper sent down onto the item stops at contact
in reality, while the model, which places the gripper where it was commanded, predicts the
item moves regardless. The collision term rules those candidates out geometrically.

With a prior (the heuristic), the best candidate replaces it only if the model predicts a
gain larger than its trust margin; with a :class:`SecondOpinion`, a second, independently
trained model must predict a gain larger than its own margin too (a two-model committee:
where two models disagree on which candidate is better, neither prediction is trusted).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import torch

from models.batched_rollout import gripper_layouts_for, rollout_candidates
from models.optimisers import Budget, Descent, Prior, descend_by_rule, optimise
from models.planning_scene import GoalParticles, PlanningScene
from models.rigid import fit_rigid_transform
from models.rollout_pool import RolloutPool, RolloutPoolError
from skills.context import SkillContext
from skills.parameter_spaces import ParameterSpace
from skills.primitive import Primitive
from skills.rotations import rotate_vector
from skills.scene import ShelfGeometry

INSIDE_WEIGHT = 10.0
COLLISION_WEIGHT_M2 = 0.01  # every approach pose fully inside something costs like 100 mm of error
COLLISION_MARGIN_M = 0.004  # boxes shrunk by this much: grazing contact is not a collision
UPRIGHT_WEIGHT_M2 = 0.01  # 1 - cos(10 deg) = 0.015 costs as much as 12 mm of position error

LOG = logging.getLogger(__name__)


@dataclass(frozen=True)
class PlanningProblem:
    """Everything one plan needs (see the module docstring)."""

    primitive: Primitive
    context: SkillContext
    space: ParameterSpace
    scene: PlanningScene
    goal: GoalParticles
    shelf: ShelfGeometry


@dataclass(frozen=True)
class SecondOpinion:
    """A second dynamics model that must confirm a plan's predicted gain over the prior.

    Attributes:
        model: The model (any particle count: it has its own problem).
        problem: The same skill, scene, goal and parameter space, sampled for ``model``.
        margin: Its trust margin, cost units (m^2): its own measured test MSE.
    """

    model: torch.nn.Module
    problem: PlanningProblem
    margin: float


@dataclass(frozen=True)
class Plan:
    """The result of one plan.

    Attributes:
        parameters: Physical parameters by name.
        cost: Its cost (m^2, see the module docstring).
        predicted_particles: (M, P, 3), the model's predicted outcome.
        predicted_error_mm: RMS distance of the goal-pose objects' predicted particles to
            their goal, mm.
        evaluated: Candidates evaluated.
        plan_time_s: Wall time of the search.
        optimiser: Which optimiser ran.
        kept_prior: The prior's centre was kept: no candidate was predicted to beat it by
            the prior's trust margin.
        prior_cost: The prior centre's cost (None without a prior).
        history: Best cost after each batch.
        second_opinion_gain: The second opinion's predicted gain of the search's best over
            the prior (cost units; None if it was not asked: no second opinion, or the
            model itself kept the prior).
        vetoed: The second opinion's gain fell short of its margin, so the prior was kept.
    """

    parameters: dict[str, float]
    cost: float
    predicted_particles: torch.Tensor
    predicted_error_mm: float
    evaluated: int
    plan_time_s: float
    optimiser: str
    history: tuple[float, ...]
    kept_prior: bool = False
    prior_cost: float | None = None
    second_opinion_gain: float | None = None
    vetoed: bool = False

    @property
    def decision(self) -> str:
        """What the plan did with its prior: ``planned`` (its best candidate replaced it, or
        there was no prior), ``kept`` (no candidate predicted better by the trust margin) or
        ``vetoed`` (the second opinion refused the replacement; the prior was kept)."""
        if self.vetoed:
            return "vetoed"
        return "kept" if self.kept_prior else "planned"


def goal_error_mm(particles: torch.Tensor, goal: GoalParticles) -> float:
    """RMS distance (mm) of the goal-pose objects' particles (M, P, 3) to their goal."""
    if not bool(goal.has_pose.any()):
        return 0.0
    squared = ((particles - goal.particles) ** 2).sum(-1)[goal.has_pose]
    return float(squared.mean().sqrt()) * 1000.0


def _outside_m(particles: torch.Tensor, shelf: ShelfGeometry) -> torch.Tensor:
    """How far each particle (..., 3) lies outside the shelf's inner volume (m, >= 0)."""
    c, s = torch.cos(torch.tensor(shelf.yaw_rad)), torch.sin(torch.tensor(shelf.yaw_rad))
    relative = particles - torch.tensor(shelf.position_in_world_m, dtype=particles.dtype)
    x = c * relative[..., 0] + s * relative[..., 1]
    y = -s * relative[..., 0] + c * relative[..., 1]
    z = relative[..., 2]
    relu = torch.relu
    return (
        relu(-x)
        + relu(x - shelf.depth_m)
        + relu(y.abs() - shelf.width_m / 2)
        + relu(-z)
        + relu(z - shelf.inner_height_m)
    )


def outcome_costs(predicted: torch.Tensor, problem: PlanningProblem) -> torch.Tensor:
    """Costs (B,) of predicted outcomes (B, M, P, 3)."""
    goal = problem.goal
    squared = ((predicted - goal.particles) ** 2).sum(-1).mean(-1)  # (B, M)
    pose = goal.has_pose.to(predicted.dtype)
    cost = (squared * pose).sum(-1) / pose.sum().clamp_min(1)
    inside = goal.inside.to(predicted.dtype)
    outside = (_outside_m(predicted, problem.shelf) ** 2).mean(-1)  # (B, M)
    cost = cost + INSIDE_WEIGHT * (outside * inside).sum(-1) / inside.sum().clamp_min(1)
    stay = ~goal.has_pose
    if bool(stay.any()):
        local = problem.scene.object_local_particles[stay]  # (S, P, 3)
        rotation, _ = fit_rigid_transform(local.expand(predicted.shape[0], -1, -1, -1), predicted[:, stay])
        axes = problem.scene.object_upright_axis[stay]
        up_z = rotation[:, torch.arange(len(axes)), 2, axes]  # z component of each upright axis
        cost = cost + UPRIGHT_WEIGHT_M2 * (1 - up_z.abs()).sum(-1)
    return cost


def collision_fraction(problem: PlanningProblem, positions_m, quaternions_wxyz, layouts) -> torch.Tensor:
    """Mean fraction (B,) of gripper particles inside a box over the approach poses."""
    count = problem.primitive.free_motion_poses
    if count == 0:
        return torch.zeros(positions_m.shape[0])
    scene = problem.scene
    # (B, A, G, 3) gripper particles at the approach poses (layout of each pose).
    particles = positions_m[:, :count, None].float() + rotate_vector(
        quaternions_wxyz[:, :count, None].float(), layouts[1 : count + 1][None]
    )
    offsets = particles[:, :, :, None] - scene.box_centres_m  # (B, A, G, Q, 3)
    local = torch.einsum("bagqi,qij->bagqj", offsets, scene.box_rotations)  # in each box's frame
    inside = ((local.abs() < (scene.box_half_sizes_m - COLLISION_MARGIN_M).clamp_min(0)).all(-1)).any(-1)
    return inside.float().mean((-1, -2))


def candidate_costs(
    model: torch.nn.Module,
    problem: PlanningProblem,
    normalised: torch.Tensor,
    prefix_cache: dict | None = None,
) -> torch.Tensor:
    """Costs (B,) of normalised parameter candidates (B, D) (differentiable).

    ``prefix_cache``: one dict per model and problem, kept across a plan's batches (see
    :func:`models.batched_rollout.rollout_candidates`).
    """
    physical = problem.space.to_physical(normalised.to(torch.float64))
    poses, layouts, predicted = _rolled(model, problem, physical, prefix_cache)
    collisions = collision_fraction(
        problem, poses.positions_in_world_m, poses.quaternions_wxyz_in_world, layouts
    )
    return outcome_costs(predicted, problem) + COLLISION_WEIGHT_M2 * collisions


def predict(
    model: torch.nn.Module,
    problem: PlanningProblem,
    physical: dict[str, float],
    prefix_cache: dict | None = None,
) -> torch.Tensor:
    """The model's predicted outcome (M, P, 3) of one physical parameter vector
    (``prefix_cache``: as in :func:`candidate_costs`)."""
    vector = torch.tensor([[physical[name] for name in problem.space.names]], dtype=torch.float64)
    with torch.no_grad():
        return _rolled(model, problem, vector, prefix_cache)[2][0]


def _rolled(
    model: torch.nn.Module, problem: PlanningProblem, physical: torch.Tensor, prefix_cache: dict | None
):
    """The key poses, gripper layouts and predicted objects (B, M, P, 3) of physical
    parameter candidates (B, D)."""
    poses = problem.primitive.key_poses(problem.context, physical)
    layouts = gripper_layouts_for(model, tuple(spec.label for spec in problem.primitive.specs))
    predicted = rollout_candidates(
        model,
        problem.scene,
        poses.positions_in_world_m,
        poses.quaternions_wxyz_in_world,
        layouts,
        prefix_cache=prefix_cache,
        parameter_free_poses=problem.primitive.parameter_free_poses,
    )
    return poses, layouts, predicted


class _Scorer:
    """The search's cost function: in ``pool``'s workers while no gradient is taken, else (or
    once the pool has failed: a warning, and the plan goes on) in this process; and gradient
    descent's descent (:meth:`descend`, by ``budget``'s step rule), in the workers too.

    ``watched`` (the prior's centre, normalised, float64): the optimisers score it as row 0 of
    their first batch, and its cost there is kept (:attr:`watched_cost`), so the plan need not
    score it again. Exact: a candidate's cost does not depend on the rest of its batch.
    """

    def __init__(
        self,
        model,
        problem: PlanningProblem,
        pool: RolloutPool | None,
        watched=None,
        budget: Budget | None = None,
    ):
        self.model, self.problem, self.watched = model, problem, watched
        self.budget = budget or Budget()
        self.pool = pool if pool is not None and pool.accepts(model) else None
        self.prefix_cache: dict = {}
        self.watched_cost: float | None = None

    def __call__(self, normalised: torch.Tensor) -> torch.Tensor:
        costs = self._costs(normalised)
        if self.watched_cost is None and self.watched is not None and len(normalised):
            if torch.equal(normalised[0].detach(), self.watched):
                self.watched_cost = float(costs[0].detach())
        return costs

    def predict(self, physical: dict[str, float]) -> torch.Tensor:
        """:func:`predict` of ``physical``, in the pool's first worker if there is one (it
        holds the plan's shared prefix and its kernels)."""
        if self.pool is not None and not self.pool.closed:
            try:
                return self.pool.predict(self.model, self.problem, physical)
            except RolloutPoolError as error:
                LOG.warning("%s; predicting in the planning process", error)
        return predict(self.model, self.problem, physical, self.prefix_cache)

    def descend(self, starts: torch.Tensor, steps: int, learning_rate: float, time_left_s: float) -> Descent:
        """Gradient descent's descent (:func:`models.optimisers.descend_by_rule`, by the
        budget's step rule): split between the pool's workers if there is one (the same
        steps), else in this process."""
        deadline = time.perf_counter() + time_left_s
        rule, trials = self.budget.step_rule, self.budget.line_search_trials
        if self.pool is not None and not self.pool.closed:
            try:
                return self.pool.descend(
                    self.model, self.problem, starts, steps, learning_rate, time_left_s, rule, trials
                )
            except RolloutPoolError as error:
                LOG.warning("%s; descending in the planning process", error)
        return descend_by_rule(
            self, starts, steps, learning_rate, deadline - time.perf_counter(), rule, trials
        )

    def _costs(self, normalised: torch.Tensor) -> torch.Tensor:
        pool = self.pool
        if pool is not None and not pool.closed and not torch.is_grad_enabled():
            try:
                return pool.costs(self.model, self.problem, normalised)
            except RolloutPoolError as error:
                LOG.warning("%s; scoring in the planning process", error)
        return candidate_costs(self.model, self.problem, normalised, self.prefix_cache)


def plan(
    model: torch.nn.Module,
    problem: PlanningProblem,
    *,
    optimiser: str,
    budget: Budget,
    seed: int = 0,
    prior: Prior | None = None,
    second_opinion: SecondOpinion | None = None,
    pool: RolloutPool | None = None,
) -> Plan:
    """Searches the skill's parameters whose predicted outcome best matches the goal.

    ``prior``: where the search looks first (:class:`models.optimisers.Prior`, normalised).
    Its centre is kept unless the best candidate is predicted to cost less by more than the
    prior's ``margin``: a model whose predictions are off by more than the gain it predicts
    cannot tell which of the two is better (``Plan.kept_prior``). ``second_opinion`` (with a
    prior only): the best candidate must also beat the prior by the second model's margin
    in that model's prediction, or the prior is kept (``Plan.vetoed``). ``pool``: score the
    search's batches in its worker processes (:mod:`models.rollout_pool`; the same costs bit
    for bit, so the same plan), run gradient descent's descent there (its starts split
    between the workers: :meth:`_Scorer.descend`), and predict the chosen outcome there; the
    second opinion (2 candidates) stays in this process. The prior's cost comes from the
    search's first batch (:class:`_Scorer`).
    """
    started = time.perf_counter()
    generator = torch.Generator().manual_seed(seed)
    centre = None if prior is None else prior.centre.to(torch.float64)
    score = _Scorer(model, problem, pool, watched=centre, budget=budget)
    result = optimise(
        optimiser,
        score,
        len(problem.space.names),
        budget,
        generator,
        prior,
        batches_per_call=score.pool.workers if score.pool is not None else 1,
        descend=score.descend,
    )
    chosen, cost, kept_prior, prior_cost = result.parameters.detach(), result.cost, False, None
    if prior is not None:
        prior_cost = score.watched_cost  # scored in the search's first batch
        if prior_cost is None:  # a centre outside the box was clamped there
            with torch.no_grad():
                prior_cost = float(candidate_costs(model, problem, centre[None], score.prefix_cache)[0])
        if cost > prior_cost - prior.margin:
            chosen, cost, kept_prior = prior.centre, prior_cost, True
    second_opinion_gain, vetoed = None, False
    if prior is not None and not kept_prior and second_opinion is not None:
        pair = torch.stack([chosen, prior.centre]).to(torch.float64)
        with torch.no_grad():
            costs = candidate_costs(second_opinion.model, second_opinion.problem, pair)
        second_opinion_gain = float(costs[1] - costs[0])
        if second_opinion_gain < second_opinion.margin:
            chosen, cost, kept_prior, vetoed = prior.centre, prior_cost, True, True
    physical = problem.space.to_physical(chosen.to(torch.float64))
    parameters = {name: float(value) for name, value in zip(problem.space.names, physical)}
    predicted = score.predict(parameters)
    return Plan(
        parameters=parameters,
        cost=cost,
        predicted_particles=predicted,
        predicted_error_mm=goal_error_mm(predicted, problem.goal),
        evaluated=result.evaluated,
        plan_time_s=time.perf_counter() - started,
        optimiser=optimiser,
        history=result.history,
        kept_prior=kept_prior,
        prior_cost=prior_cost,
        second_opinion_gain=second_opinion_gain,
        vetoed=vetoed,
    )
