"""Planning a cell's skill: the cell, the perceived scene and the demonstration to a plan.

:class:`SkillPlanner` holds the loaded dynamics model of each skill (the shipped defaults
or named checkpoints) and the demonstration; :meth:`SkillPlanner.problem` maps the
demonstration's keyframe onto the current scene (:func:`skills.goals.goals_for`) and
:meth:`SkillPlanner.plan` runs the cell's configured optimiser and budget. With second-opinion
models (the cell's ``model.second_opinion``), a planned candidate replaces the heuristic only
if both models predict it is better by more than their own test errors
(:meth:`SkillPlanner.second_opinion`). :meth:`SkillPlanner.plan` is the one place a plan call
is assembled (the tree's services and ``bench control`` both go through it).

:func:`load_planner_parts` loads the demonstration and the per-skill dynamics models of a
planned run (the shipped checkpoints of ``model.kind``, or ``model.checkpoints``; compiled
with ``model.compile``), :func:`start_pool` starts the worker processes of
``planner.workers``, and :func:`fill_goal_errors` writes each object's distance to the last
planned step's goal into a run report.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from executive.backends.session import UnsupportedCellError
from executive.cell.skills import CellSkills
from executive.config.loading import CHECKPOINT_DIR, LoadedCell
from models.planning.costs import PlanningProblem, goal_error_mm
from models.planning.optimisers import Budget, Prior
from models.planning.planner import Ensemble, Plan, SecondOpinion, plan
from models.planning.rollout_pool import RolloutPool
from models.planning.scene import GoalParticles, goal_particles, planning_scene
from skills.context import SkillContext
from skills.feasibility import scene_space
from skills.goals import Demonstration, SkillGoal, goals_for
from skills.heuristics import heuristic_parameters
from skills.parameter_spaces import ParameterSpace
from skills.registry import primitive
from skills.scene import SceneState


def default_checkpoint(skill: str, kind: str) -> Path:
    """The shipped checkpoint of ``kind`` (ours, robocraft, object) for ``skill``."""
    return CHECKPOINT_DIR / f"{skill}_{kind}.pt"


def particles_per_object(model: torch.nn.Module) -> int:
    """The particles per object a ``uniform`` model was trained with (32 if unset)."""
    return getattr(model.config, "particles_per_object", None) or 32


def model_scene(scene: SceneState, model: torch.nn.Module):
    """``scene`` as ``model`` sees it: its particle layout and count (a :class:`PlanningScene`)."""
    return planning_scene(
        scene, particles_per_object(model), getattr(model.config, "particle_layout", "uniform")
    )


COORDINATES = 3  # the test MSE is a mean over coordinates; the cost's squared distances sum them


def trust_margin_m2(model: torch.nn.Module, trust_margin: str) -> float:
    """A model's trust margin in cost units (m^2) with ``trust_margin="test_error"``: its
    measured test error as a squared distance per particle, 3 x its test MSE (a mean over
    particles and coordinates; 0 if never measured); else 0."""
    if trust_margin == "test_error" and getattr(model, "test_mse_mm2", None) is not None:
        return COORDINATES * float(model.test_mse_mm2) * 1e-6
    return 0.0


def heuristic_prior(
    skill: str,
    context: SkillContext,
    space: ParameterSpace,
    *,
    fraction: float,
    spread: float,
    model: torch.nn.Module | None = None,
    trust_margin: str = "none",
) -> Prior:
    """The search prior of a plan: the skill's heuristic parameters for ``context``.

    ``trust_margin="test_error"`` sets the prior's margin to ``model``'s measured test MSE
    (``model.test_mse_mm2``, in m^2 like the cost; 0 if it was never measured).
    """
    physical = heuristic_parameters(skill, context, space)
    vector = torch.tensor([physical[name] for name in space.names], dtype=torch.float64)
    margin = trust_margin_m2(model, trust_margin) if model is not None else 0.0
    return Prior(centre=space.to_normalised(vector), fraction=fraction, spread=spread, margin=margin)


@dataclass(frozen=True)
class ProblemParts:
    """A planning problem and the goal it came from (for reports)."""

    problem: PlanningProblem
    goal: SkillGoal
    particles_goal: GoalParticles


class SkillPlanner:
    """Plans the skills of one cell against one demonstration.

    Args:
        cell: The cell.
        skills: The cell's skills (parameter spaces, contexts).
        demonstration: The keyframes.
        models: Per skill, a loaded dynamics model.
        second_opinions: Per skill, a second model that must confirm a plan's gain over the
            heuristic (none by default).
        pool: Worker processes that score the searches' candidates (:mod:`models.planning.rollout_pool`;
            owned by the caller, who closes it); None scores them in this process.
        ensembles: Per skill, further models that re-score each plan's best candidates
            (:class:`models.planning.planner.Ensemble`; none by default).
    """

    def __init__(
        self,
        cell: LoadedCell,
        skills: CellSkills,
        demonstration: Demonstration,
        models: dict[str, torch.nn.Module],
        second_opinions: dict[str, torch.nn.Module] | None = None,
        pool: RolloutPool | None = None,
        ensembles: dict[str, list[torch.nn.Module]] | None = None,
    ):
        self.cell, self.skills, self.demonstration, self.models = cell, skills, demonstration, models
        self.second_opinions = second_opinions or {}
        self.pool = pool
        self.ensembles = ensembles or {}

    def problem(self, skill: str, scene: SceneState, settings=None) -> ProblemParts:
        """The planning problem of ``skill`` from ``scene``.

        ``settings``: anything with the planner section's ``cost`` (default: the cell's
        ``planner``); the success thresholds are the cell's ``success`` section.
        """
        context = self.skills.context(scene)
        goal = goals_for(self.demonstration, skill, scene, lean_sign=float(context.lean_sign))
        planning = model_scene(scene, self.models[skill])
        chosen = primitive(skill)
        particles_goal = goal_particles(planning, goal, item_inside=chosen.item_must_end_inside)
        problem = PlanningProblem(
            primitive=chosen,
            context=context,
            space=scene_space(skill, context, self.skills.space(skill)),
            scene=planning,
            goal=particles_goal,
            shelf=scene.shelf,
            cost=getattr(settings, "cost", None) or self.cell.config.planner.cost,
            max_tilt_deg=self.cell.config.success.max_tilt_deg,
            in_shelf_margin_m=self.cell.config.success.in_shelf_margin_m,
        )
        return ProblemParts(problem, goal, particles_goal)

    def budget(self, skill: str, scale: float = 1.0, settings=None) -> tuple[str, Budget]:
        """The optimiser and budget of a plan of ``skill``.

        ``settings``: anything with the planner section's ``optimizer``, ``samples``,
        ``iterations`` and ``time_limit_s`` (default: the cell's ``planner``; the tree passes
        its request's budget); ``scale`` multiplies the samples.
        """
        config = settings or self.cell.config.planner
        return config.optimizer, Budget(
            samples=max(1, int(config.samples * scale)),
            iterations=config.iterations,
            time_limit_s=config.time_limit_s,
        )

    def prior(self, parts: ProblemParts, prior: str | None = None, settings=None) -> Prior | None:
        """The search prior for ``parts``.

        ``settings``: anything with the planner section's ``prior``, ``prior_fraction``,
        ``prior_spread`` and ``trust_margin`` (default: the cell's ``planner``; the tree
        passes its request's budget); ``prior`` overrides its ``prior``.
        """
        config = settings or self.cell.config.planner
        if (prior or config.prior) == "none":
            return None
        problem = parts.problem
        return heuristic_prior(
            problem.primitive.name,
            problem.context,
            problem.space,
            fraction=config.prior_fraction,
            spread=config.prior_spread,
            model=self.models[problem.primitive.name],
            trust_margin=config.trust_margin,
        )

    def second_opinion(self, parts: ProblemParts, scene: SceneState, settings=None) -> SecondOpinion | None:
        """The second model's view of ``parts`` (same skill, goal and parameter space, the
        scene sampled with that model's particle count), or None if the skill has none.

        ``settings``: anything with the planner section's ``trust_margin`` (default: the
        cell's ``planner``), which sets the second model's margin as it sets the first's.
        """
        skill = parts.problem.primitive.name
        model = self.second_opinions.get(skill)
        if model is None:
            return None
        planning = model_scene(scene, model)
        goal = goal_particles(planning, parts.goal, item_inside=parts.problem.primitive.item_must_end_inside)
        problem = dataclasses.replace(parts.problem, scene=planning, goal=goal)
        config = settings or self.cell.config.planner
        return SecondOpinion(model=model, problem=problem, margin=trust_margin_m2(model, config.trust_margin))

    def ensemble(self, parts: ProblemParts, scene: SceneState) -> Ensemble | None:
        """The further models' view of ``parts`` (each with the scene sampled as it sees it),
        or None if the skill has none."""
        members = self.ensembles.get(parts.problem.primitive.name, [])
        if not members:
            return None
        views = []
        for member in members:
            planning = model_scene(scene, member)
            goal = goal_particles(
                planning, parts.goal, item_inside=parts.problem.primitive.item_must_end_inside
            )
            views.append((member, dataclasses.replace(parts.problem, scene=planning, goal=goal)))
        config = self.cell.config.model
        return Ensemble(
            tuple(views), top_k=config.ensemble_top_k, spread_weight=config.ensemble_spread_weight
        )

    def plan(
        self,
        skill: str,
        scene: SceneState,
        *,
        scale: float = 1.0,
        seed: int = 0,
        settings=None,
        space: ParameterSpace | None = None,
        prior: str | None = None,
    ) -> tuple[Plan, ProblemParts]:
        """Plans ``skill`` from ``scene``: the one place a plan call is assembled.

        Args:
            skill: The skill.
            scene: The perceived scene.
            scale: Multiplies the budget's samples.
            seed: The search's seed.
            settings: The budget and prior settings, anything with the planner section's
                fields (default: the cell's ``planner``; the tree passes its request's).
            space: The parameter space (default: the cell's bounds of ``skill``; a fallback's
                bound overrides give another); either way narrowed to what the scene allows
                (:func:`skills.feasibility.scene_space`).
            prior: Overrides the settings' ``prior`` (``heuristic`` or ``none``).
        """
        parts = self.problem(skill, scene, settings)
        if space is not None:
            narrowed = scene_space(skill, parts.problem.context, space)
            parts = dataclasses.replace(parts, problem=dataclasses.replace(parts.problem, space=narrowed))
        optimiser, budget = self.budget(skill, scale, settings)
        result = plan(
            self.models[skill],
            parts.problem,
            optimiser=optimiser,
            budget=budget,
            seed=seed,
            prior=self.prior(parts, prior, settings=settings),
            second_opinion=self.second_opinion(parts, scene, settings=settings),
            ensemble=self.ensemble(parts, scene),
            pool=self.pool,
        )
        return result, parts

    @staticmethod
    def particles_of(scene: SceneState, parts: ProblemParts) -> torch.Tensor:
        """The particles (M, P, 3) of ``scene``'s objects, as the problem's scene samples them."""
        sampled = parts.problem.scene
        return planning_scene(
            scene, sampled.object_particles.shape[1], sampled.particle_layout
        ).object_particles

    def achieved_error_mm(self, parts: ProblemParts, scene_after: SceneState) -> float:
        """RMS distance (mm) of the goal-pose objects to their goal in the scene after the skill."""
        return goal_error_mm(self.particles_of(scene_after, parts), parts.particles_goal)


def load_planner_parts(cell: LoadedCell, kind: str | None = None):
    """The demonstration and the per-skill dynamics models a planned run needs.

    Returns:
        (demonstration, models, second_opinions): the models by skill, and by skill the
        second-opinion models of the cell's ``model.second_opinion`` (empty without one, or
        when ``kind`` is not the cell's own model kind: the committee belongs to that model).

    Raises:
        UnsupportedCellError: No demonstration is configured, or a checkpoint is missing.
    """
    from executive.config.demonstrations import DemonstrationError, load_demonstration

    config = cell.config
    if config.demonstration is None:
        raise UnsupportedCellError(
            "demonstration: a planned run needs a demonstration file (or use --heuristic)"
        )
    try:
        demonstration = load_demonstration(cell.resolve(config.demonstration))
    except DemonstrationError as error:
        raise UnsupportedCellError(str(error).splitlines()[0]) from None
    kind = kind or config.model.kind
    own_kind = kind == config.model.kind
    models, second_opinions = {}, {}
    for step in config.skills:
        path = (
            cell.resolve(config.model.checkpoints[step.skill])
            if step.skill in config.model.checkpoints and own_kind
            else default_checkpoint(step.skill, kind)
        )
        models[step.skill] = _load(path, config.model.compile)
        if config.model.second_opinion is not None and own_kind:
            path = default_checkpoint(step.skill, config.model.second_opinion)
            second_opinions[step.skill] = _load(path, compile_propagation=False)  # 2 candidates a plan
    return demonstration, models, second_opinions


def load_ensembles(cell: LoadedCell, kind: str | None = None) -> dict[str, list[torch.nn.Module]]:
    """Per skill, the cell's ``model.ensemble`` members that exist as shipped checkpoints
    (none when ``kind`` is not the cell's own model kind: the ensemble belongs to that model)."""
    config = cell.config.model
    if (kind or config.kind) != config.kind:
        return {}
    ensembles = {}
    for step in cell.config.skills:
        paths = [default_checkpoint(step.skill, member) for member in config.ensemble]
        members = [_load(path, config.compile) for path in paths if path.exists()]
        if members:
            ensembles[step.skill] = members
    return ensembles


def start_pool(cell: LoadedCell, workers: int | None = None):
    """A :class:`models.planning.rollout_pool.RolloutPool` of ``workers`` processes (default: the
    cell's ``planner.workers``), or None for 0. The caller closes it."""
    from models.planning.rollout_pool import RolloutPool

    workers = cell.config.planner.workers if workers is None else workers
    return RolloutPool(workers) if workers > 0 else None


def _load(path, compile_propagation: bool):
    from models.dynamics.training import TrainingError, load_planning_model

    try:
        return load_planning_model(path, compile_propagation=compile_propagation)
    except TrainingError as error:
        raise UnsupportedCellError(f"model: {error}") from None


def fill_goal_errors(report: dict[str, Any], planner, parts, scene) -> None:
    """Per object, the RMS distance (mm) of its particles to the last planned step's goal."""
    from models.planning.costs import goal_error_mm
    from models.planning.scene import GoalParticles

    goal = parts.particles_goal
    particles = planner.particles_of(scene, parts)
    for index, name in enumerate(parts.problem.scene.names):
        if not bool(goal.has_pose[index]):
            continue
        single = GoalParticles(
            goal.particles[index : index + 1],
            goal.has_pose[index : index + 1],
            goal.inside[index : index + 1],
        )
        error = goal_error_mm(particles[index : index + 1], single)
        for entry in report["objects"]:
            if entry["name"] == name:
                entry["goal_error_mm"] = round(error, 2)
