"""The planning cost: a candidate's predicted outcome scored against a keyframe goal.

One home for what a plan minimises, imported by the planner (:mod:`models.planning.planner`)
and by the rollout workers (:mod:`models.planning.rollout_pool`) alike.

Cost of a candidate (m^2): the mean squared distance of each goal-pose object's particles
to their goal (known correspondence), averaged over those objects; plus
``INSIDE_WEIGHT`` x the mean squared distance by which the particles of objects that must
stay in the shelf lie outside its inner volume; plus ``UPRIGHT_WEIGHT_M2`` x (1 - cos tilt)
for objects with a stay-upright goal; plus ``COLLISION_WEIGHT_M2`` x the fraction of the
gripper's particles that lie inside an object or fixture box at the primitive's approach
poses (:attr:`skills.primitive.Primitive.free_motion_poses`). NB: the dynamics model was
trained on motions the arm really made; a gripper sent down onto the item stops at contact
in reality, while the model, which places the gripper where it was commanded, predicts the
item moves regardless. The collision term rules those candidates out geometrically; a
gripper particle inside a fixture's box (a wall, the board, the table) at an approach pose
rejects the candidate outright (``FIXTURE_REJECTION_M2``, more than any outcome costs).

With ``cost="success"`` (:attr:`PlanningProblem.cost`) the cost measures what the cell's
success check (:mod:`executive.success_check`) judges, and the keyframe cost above only
breaks ties: each object that must end inside the shelf gets a violation, its predicted
tilt above ``max_tilt_deg`` in units of that threshold plus its worst bounding-box corner's
protrusion beyond ``in_shelf_margin_m`` in units of that margin (the corners of its box moved
by the rigid transform fitted to its predicted particles, measured exactly as the check
measures them); the worst object's violation times ``SUCCESS_WEIGHT_M2`` is added. A
predicted success costs its keyframe cost alone; a predicted failure costs at least that
much more than any keyframe cost.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from models.dynamics.rigid import fit_rigid_transform
from models.planning.batched_rollout import gripper_layouts_for, rollout_candidates
from models.planning.scene import GoalParticles, PlanningScene
from skills.context import SkillContext
from skills.geometry.batched_rotations import rotate_vector
from skills.parameter_spaces import ParameterSpace
from skills.primitive import Primitive
from skills.scene import ShelfGeometry

INSIDE_WEIGHT = 10.0
COLLISION_WEIGHT_M2 = 0.01  # every approach pose fully inside something costs like 100 mm of error
# A gripper particle inside a fixture (a wall, the board, the table) at an approach pose:
# the candidate is rejected, costing more than any outcome can (SUCCESS_WEIGHT_M2 is 1).
FIXTURE_REJECTION_M2 = 100.0
COLLISION_MARGIN_M = 0.004  # boxes shrunk by this much: grazing contact is not a collision
UPRIGHT_WEIGHT_M2 = 0.01  # 1 - cos(10 deg) = 0.015 costs as much as 12 mm of position error
SUCCESS_WEIGHT_M2 = 1.0  # a violation of one threshold costs as much as 1 m of position error
COSTS = ("keyframe", "success")


@dataclass(frozen=True)
class PlanningProblem:
    """Everything one plan needs (see the module docstring).

    ``cost``: :data:`COSTS`; ``max_tilt_deg`` and ``in_shelf_margin_m``: the cell's success
    check, which the ``success`` cost measures.
    """

    primitive: Primitive
    context: SkillContext
    space: ParameterSpace
    scene: PlanningScene
    goal: GoalParticles
    shelf: ShelfGeometry
    cost: str = "keyframe"
    max_tilt_deg: float = 10.0
    in_shelf_margin_m: float = 0.01


@dataclass(frozen=True)
class PredictedOutcomes:
    """What a batch of B candidates is predicted to do to the scene's M objects.

    Attributes:
        cost: (B,) the problem's cost (m^2).
        tilt_deg: (B, M) each object's final tilt of its upright axis from vertical.
        protrusion_m: (B, M) how far each object's worst box corner ends outside the shelf's
            inner volume (0 inside), as :func:`executive.success_check.check_success` measures it.
        particles: (B, M, P, 3) the predicted particles, world frame.
    """

    cost: torch.Tensor
    tilt_deg: torch.Tensor
    protrusion_m: torch.Tensor
    particles: torch.Tensor


def goal_error_mm(particles: torch.Tensor, goal: GoalParticles) -> float:
    """RMS distance (mm) of the goal-pose objects' particles (M, P, 3) to their goal."""
    if not bool(goal.has_pose.any()):
        return 0.0
    squared = ((particles - goal.particles) ** 2).sum(-1)[goal.has_pose]
    return float(squared.mean().sqrt()) * 1000.0


def _beyond_walls_m(points: torch.Tensor, shelf: ShelfGeometry) -> torch.Tensor:
    """Signed distances (..., 5) of points (..., 3) beyond the inner volume's five faces
    (the opening, the back, the side walls, the board, the top), in the shelf frame (m; > 0 outside)."""
    c, s = torch.cos(torch.tensor(shelf.yaw_rad)), torch.sin(torch.tensor(shelf.yaw_rad))
    relative = points - torch.tensor(shelf.position_in_world_m, dtype=points.dtype)
    x = c * relative[..., 0] + s * relative[..., 1]
    y = -s * relative[..., 0] + c * relative[..., 1]
    z = relative[..., 2]
    return torch.stack(
        [-x, x - shelf.depth_m, y.abs() - shelf.width_m / 2, -z, z - shelf.inner_height_m], dim=-1
    )


def _outside_m(particles: torch.Tensor, shelf: ShelfGeometry) -> torch.Tensor:
    """How far each particle (..., 3) lies outside the shelf's inner volume (m, >= 0)."""
    return torch.relu(_beyond_walls_m(particles, shelf)).sum(-1)


_CORNER_SIGNS = torch.tensor(
    [[sx, sy, sz] for sx in (-1.0, 1.0) for sy in (-1.0, 1.0) for sz in (-1.0, 1.0)]
)  # (8, 3), the order of skills.scene.ObjectState.corners_in_world_m


def _protrusion_m(points: torch.Tensor, shelf: ShelfGeometry) -> torch.Tensor:
    """How far the worst of ``points`` (..., N, 3) lies outside the inner volume (..., m, >= 0):
    :meth:`skills.scene.ShelfGeometry.protrusion_m`, batched."""
    return _beyond_walls_m(points, shelf).amax(dim=(-1, -2)).clamp_min(0.0)


def object_outcomes(predicted: torch.Tensor, problem: PlanningProblem) -> tuple[torch.Tensor, torch.Tensor]:
    """Each object's final tilt (B, M, deg) and box-corner protrusion (B, M, m) in predicted
    outcomes (B, M, P, 3): the rigid transform from its local particles to its predicted
    particles, applied to its upright axis and to the 8 corners of its box."""
    scene = problem.scene
    count = predicted.shape[1]
    local = scene.object_local_particles.to(predicted.dtype)
    rotation, translation = fit_rigid_transform(local.expand(predicted.shape[0], -1, -1, -1), predicted)
    axes = scene.object_upright_axis
    up_z = rotation[:, torch.arange(count), 2, axes].abs().clamp(max=1.0)  # (B, M)
    tilt_deg = torch.rad2deg(torch.acos(up_z))
    half = scene.box_half_sizes_m[:count].to(predicted.dtype)  # objects come first among the boxes
    corners = _CORNER_SIGNS.to(predicted.dtype) * half[:, None, :]  # (M, 8, 3)
    world = torch.einsum("bmij,mkj->bmki", rotation, corners) + translation[:, :, None, :]
    return tilt_deg, _protrusion_m(world, problem.shelf)


def success_violation(
    tilt_deg: torch.Tensor, protrusion_m: torch.Tensor, problem: PlanningProblem
) -> torch.Tensor:
    """The worst judged object's violation (B,) of the success check (module docstring): 0 for
    a predicted success. Judged: the objects that must end inside the shelf."""
    judged = problem.goal.inside
    if not bool(judged.any()):
        return torch.zeros(tilt_deg.shape[0], dtype=tilt_deg.dtype)
    over_tilt = torch.relu(tilt_deg - problem.max_tilt_deg) / problem.max_tilt_deg
    margin = max(problem.in_shelf_margin_m, 1e-3)
    over_protrusion = torch.relu(protrusion_m - problem.in_shelf_margin_m) / margin
    return (over_tilt + over_protrusion)[:, judged].amax(-1)


def predicted_verdict(particles: torch.Tensor, problem: PlanningProblem) -> tuple[float | None, bool]:
    """The success check on one predicted outcome (M, P, 3): the largest final tilt of the
    objects that must end inside the shelf (deg; None if there are none), and whether every
    one of them passes the check's tilt and protrusion."""
    tilt_deg, protrusion_m = object_outcomes(particles[None].double(), problem)
    judged = problem.goal.inside
    if not bool(judged.any()):
        return None, True
    violation = float(success_violation(tilt_deg, protrusion_m, problem)[0])
    return float(tilt_deg[0, judged].max()), violation == 0.0


def outcome_costs(predicted: torch.Tensor, problem: PlanningProblem) -> torch.Tensor:
    """Costs (B,) of predicted outcomes (B, M, P, 3) (the problem's ``cost``)."""
    cost = keyframe_costs(predicted, problem)
    if problem.cost == "success":
        tilt_deg, protrusion_m = object_outcomes(predicted, problem)
        cost = cost + SUCCESS_WEIGHT_M2 * success_violation(tilt_deg, protrusion_m, problem)
    return cost


def keyframe_costs(predicted: torch.Tensor, problem: PlanningProblem) -> torch.Tensor:
    """The keyframe costs (B,) of predicted outcomes (B, M, P, 3) (the module docstring's
    first paragraph)."""
    goal = problem.goal
    squared = ((predicted - goal.particles) ** 2).sum(-1).mean(-1)  # (B, M)
    pose = goal.has_pose.to(predicted.dtype)
    cost = (squared * pose).sum(-1) / pose.sum().clamp_min(1)
    inside = goal.inside.to(predicted.dtype)
    outside = (_outside_m(predicted, problem.shelf) ** 2).mean(-1)  # (B, M)
    cost = cost + INSIDE_WEIGHT * (outside * inside).sum(-1) / inside.sum().clamp_min(1)
    stay = ~goal.has_pose
    if bool(stay.any()):
        local = problem.scene.object_local_particles[stay].to(predicted.dtype)  # (S, P, 3)
        rotation, _ = fit_rigid_transform(local.expand(predicted.shape[0], -1, -1, -1), predicted[:, stay])
        axes = problem.scene.object_upright_axis[stay]
        up_z = rotation[:, torch.arange(len(axes)), 2, axes]  # z component of each upright axis
        cost = cost + UPRIGHT_WEIGHT_M2 * (1 - up_z.abs()).sum(-1)
    return cost


def approach_penalty(problem: PlanningProblem, positions_m, quaternions_wxyz, layouts) -> torch.Tensor:
    """The collision terms of the cost (B,): ``COLLISION_WEIGHT_M2`` x the collision fraction
    plus ``FIXTURE_REJECTION_M2`` where the gripper would enter a fixture."""
    inside = _inside_boxes(problem, positions_m, quaternions_wxyz, layouts)
    if inside is None:
        return torch.zeros(positions_m.shape[0])
    objects = problem.scene.object_particles.shape[0]
    fraction = inside.any(-1).float().mean((-1, -2))
    fixture = inside[..., objects:].any(-1).any(-1).any(-1)
    return COLLISION_WEIGHT_M2 * fraction + FIXTURE_REJECTION_M2 * fixture.float()


def _inside_boxes(problem: PlanningProblem, positions_m, quaternions_wxyz, layouts) -> torch.Tensor | None:
    """(B, A, G, Q): gripper particle g at approach pose a inside box q (objects, then
    fixtures, each shrunk by ``COLLISION_MARGIN_M``); None without approach poses."""
    count = problem.primitive.free_motion_poses
    if count == 0:
        return None
    scene = problem.scene
    # (B, A, G, 3) gripper particles at the approach poses (layout of each pose).
    particles = positions_m[:, :count, None].float() + rotate_vector(
        quaternions_wxyz[:, :count, None].float(), layouts[1 : count + 1][None]
    )
    offsets = particles[:, :, :, None] - scene.box_centres_m  # (B, A, G, Q, 3)
    local = torch.einsum("bagqi,qij->bagqj", offsets, scene.box_rotations)  # in each box's frame
    return (local.abs() < (scene.box_half_sizes_m - COLLISION_MARGIN_M).clamp_min(0)).all(-1)


def candidate_costs(
    model: torch.nn.Module,
    problem: PlanningProblem,
    normalised: torch.Tensor,
    prefix_cache: dict | None = None,
) -> torch.Tensor:
    """Costs (B,) of normalised parameter candidates (B, D) (differentiable).

    ``prefix_cache``: one dict per model and problem, kept across a plan's batches (see
    :func:`models.planning.batched_rollout.rollout_candidates`).
    """
    physical = problem.space.to_physical(normalised.to(torch.float64))
    poses, layouts, predicted = _rolled(model, problem, physical, prefix_cache)
    penalty = approach_penalty(problem, poses.positions_in_world_m, poses.quaternions_wxyz_in_world, layouts)
    return outcome_costs(predicted, problem) + penalty


def predicted_outcomes(
    model: torch.nn.Module,
    problem: PlanningProblem,
    normalised: torch.Tensor,
    prefix_cache: dict | None = None,
) -> PredictedOutcomes:
    """The costs of normalised candidates (B, D), as :func:`candidate_costs`, with each
    object's predicted final tilt and protrusion and the predicted particles."""
    physical = problem.space.to_physical(normalised.to(torch.float64))
    poses, layouts, predicted = _rolled(model, problem, physical, prefix_cache)
    penalty = approach_penalty(problem, poses.positions_in_world_m, poses.quaternions_wxyz_in_world, layouts)
    tilt_deg, protrusion_m = object_outcomes(predicted, problem)
    return PredictedOutcomes(
        cost=outcome_costs(predicted, problem) + penalty,
        tilt_deg=tilt_deg,
        protrusion_m=protrusion_m,
        particles=predicted,
    )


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
