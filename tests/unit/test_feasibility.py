"""Feasibility from the scene: parameter spaces narrowed to the walls and the free space, and
candidates that would put the gripper into a fixture rejected."""

import numpy as np
import pytest
import torch

from models.planning.costs import FIXTURE_REJECTION_M2, PlanningProblem, approach_penalty
from models.planning.scene import GoalParticles, planning_scene
from skills import registry
from skills.feasibility import feasible_interval, scene_space
from skills.heuristics import heuristic_parameters
from skills.parameter_spaces import ParameterSpace
from skills.scene import GripperState, ObjectState, SceneState, ShelfGeometry
from skills.sweep import GRIPPER_HALF_THICKNESS_M, SWEEP_MIN_START_CLEARANCE_M, SWEEP_WRIST_ROOM_M
from skills.transport import FINGER_CLEARANCE_M
from tests.unit.test_primitives import SPACES, _context


def test_an_interval_is_intersected_and_never_empty():
    assert feasible_interval(0.0, 0.1, (-0.17, 0.17)) == (0.0, 0.1)
    assert feasible_interval(-0.3, 0.3, (-0.17, 0.17)) == (-0.17, 0.17)
    assert feasible_interval(0.06, 0.04, (-0.17, 0.17)) == pytest.approx((0.05, 0.05))  # no fit: the midpoint
    assert feasible_interval(0.2, 0.3, (-0.17, 0.17)) == (0.17, 0.17)  # beyond the cell: its nearest bound
    assert feasible_interval(-0.3, -0.2, (-0.17, 0.17)) == (-0.17, -0.17)


@pytest.mark.parametrize("lean_sign", [1.0, -1.0])
@pytest.mark.parametrize("width_m, stack_m", [(0.35, 0.12), (0.22, 0.10), (0.18, 0.14), (0.18, 0.20)])
def test_sweep_starts_inside_the_walls_whatever_the_cells_bounds(lean_sign, width_m, stack_m):
    half = width_m / 2
    free_start_u = -half + stack_m  # the objects' side of the free space, lean sign times y
    context = _context(
        shelf_width_m=width_m,
        lean_sign=lean_sign,
        free_start_m=lean_sign * free_start_u,
        free_end_m=lean_sign * half,
        stack_thickness_m=stack_m,
    )
    cell = SPACES["sweep"]  # y_m in [-0.17, 0.17], as every shipped cell
    narrowed = scene_space("sweep", context, cell)
    ((low, high),) = [(lo, hi) for name, lo, hi in narrowed.bounds if name == "y_m"]
    starts_u = sorted(lean_sign * np.array([low, high]))
    assert starts_u[0] >= -half + GRIPPER_HALF_THICKNESS_M  # the fingers clear both walls
    assert starts_u[1] <= half - GRIPPER_HALF_THICKNESS_M
    room = half - free_start_u
    if room >= SWEEP_MIN_START_CLEARANCE_M + SWEEP_WRIST_ROOM_M:
        assert starts_u[0] == pytest.approx(free_start_u + SWEEP_MIN_START_CLEARANCE_M)  # beside the objects
        assert starts_u[1] == pytest.approx(half - SWEEP_WRIST_ROOM_M)  # the wrist clears the free wall
    else:  # too narrow for both: one start, halfway between what each side asks for
        middle = (free_start_u + SWEEP_MIN_START_CLEARANCE_M + half - SWEEP_WRIST_ROOM_M) / 2
        expected = min(middle, half - GRIPPER_HALF_THICKNESS_M)
        assert starts_u == pytest.approx([expected, expected])
    start = heuristic_parameters("sweep", context, cell)["y_m"]
    assert low - 1e-12 <= start <= high + 1e-12
    d_low, d_high = dict((n, (lo, hi)) for n, lo, hi in narrowed.bounds)["d_m"]
    end_u = max(starts_u) - d_high  # the longest slide from the farthest start
    assert end_u >= -half + GRIPPER_HALF_THICKNESS_M - 1e-12


@pytest.mark.parametrize("lean_sign", [1.0, -1.0])
def test_transport_inserts_into_the_free_slot(lean_sign):
    half, free_start_u, thickness = 0.11, 0.0, 0.04
    context = _context(
        shelf_width_m=2 * half,
        lean_sign=lean_sign,
        free_start_m=lean_sign * free_start_u,
        free_end_m=lean_sign * half,
        item_size_m=[0.16, 0.26, thickness],
    )
    narrowed = scene_space("transport", context, SPACES["transport"])
    low, high = dict((n, (lo, hi)) for n, lo, hi in narrowed.bounds)["y_m"]
    room = thickness / 2 + FINGER_CLEARANCE_M
    assert sorted(lean_sign * np.array([low, high])) == pytest.approx([free_start_u + room, half - room])
    untouched = {n: (lo, hi) for n, lo, hi in SPACES["transport"].bounds if n != "y_m"}
    assert {n: (lo, hi) for n, lo, hi in narrowed.bounds if n != "y_m"} == untouched


def test_a_primitive_without_scene_limits_keeps_the_cells_space():
    space = ParameterSpace.from_bounds(
        "push", {"x_m": (-0.05, 0.05), "y_m": (-0.2, -0.1), "d_m": (0.02, 0.12)}
    )
    assert scene_space("push", _context(), space) is space


def test_a_candidate_entering_a_wall_is_rejected():
    shelf = ShelfGeometry(
        position_in_world_m=(0.0, 0.0, 0.8), yaw_rad=0.0, width_m=0.2, depth_m=0.25, inner_height_m=0.4
    )
    wall = ObjectState(  # the +y side wall, 2 cm thick, outside the inner width
        name="wall_right",
        role="fixture",
        size_m=(0.25, 0.02, 0.2),
        position_in_world_m=(0.125, 0.11, 0.9),
        quaternion_wxyz_in_world=(1.0, 0.0, 0.0, 0.0),
        upright_axis=2,
    )
    box = ObjectState(
        name="box",
        role="shelf",
        size_m=(0.16, 0.04, 0.28),
        position_in_world_m=(0.125, -0.07, 0.94),
        quaternion_wxyz_in_world=(1.0, 0.0, 0.0, 0.0),
        upright_axis=2,
    )
    gripper = GripperState(
        position_in_world_m=(-0.1, 0, 1.0), quaternion_wxyz_in_world=(1, 0, 0, 0), fingerpad_distance_m=0.0
    )
    scene = SceneState(objects=(box,), fixtures=(wall,), shelf=shelf, gripper=gripper, time_s=0.0)
    planning = planning_scene(scene, 8, "corners")
    goal = GoalParticles(
        planning.object_particles, torch.zeros(1, dtype=torch.bool), torch.ones(1, dtype=torch.bool)
    )
    problem = PlanningProblem(registry.primitive("sweep"), None, None, planning, goal, shelf)
    key_poses = len(registry.primitive("sweep").specs)
    layouts = torch.zeros(key_poses + 1, 1, 3)  # one gripper particle at the grip site
    positions = torch.tensor(
        [[0.125, 0.03, 0.9], [0.125, 0.11, 0.9], [0.125, -0.07, 0.94]], dtype=torch.float64
    )
    positions = positions[:, None].expand(3, key_poses, 3)  # free space / inside the wall / inside the box
    quaternions = torch.tensor([1.0, 0.0, 0.0, 0.0]).expand(3, key_poses, 4)
    penalty = approach_penalty(problem, positions, quaternions, layouts)
    assert float(penalty[0]) == 0.0
    assert float(penalty[1]) >= FIXTURE_REJECTION_M2
    assert 0.0 < float(penalty[2]) < 1.0  # an object: the soft collision term only
