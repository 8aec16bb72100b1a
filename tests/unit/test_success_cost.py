"""The ``success`` planning cost measures what the success check judges, on hand-made scenes."""

import math

import numpy as np
import pytest
import torch

from executive.success_check import check_success
from models.planning.costs import (
    PlanningProblem,
    keyframe_costs,
    object_outcomes,
    outcome_costs,
    success_violation,
)
from models.planning.scene import GoalParticles, planning_scene
from skills.geometry.rotations import matrix_to_quaternion, rotation_about
from skills.scene import GripperState, ObjectState, SceneState, ShelfGeometry

SHELF = ShelfGeometry(
    position_in_world_m=(0.0, -0.05, 0.81), yaw_rad=0.3, width_m=0.35, depth_m=0.25, inner_height_m=0.40
)
SIZE_M = (0.16, 0.04, 0.28)
GRIPPER = GripperState(
    position_in_world_m=(-0.1, 0.0, 1.0), quaternion_wxyz_in_world=(1, 0, 0, 0), fingerpad_distance_m=0.08
)


def _box(name, *, y_in_shelf=0.0, x_in_shelf=0.125, tilt_deg=0.0, about="x", yaw_deg=0.0):
    rotation = rotation_about("z", SHELF.yaw_rad + math.radians(yaw_deg)) @ rotation_about(
        about, math.radians(tilt_deg)
    )
    corners = (
        np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * np.array(SIZE_M) / 2
    ) @ rotation.T
    centre = SHELF.to_world_frame(np.array([x_in_shelf, y_in_shelf, 0.0])) + np.array(
        [0, 0, -corners[:, 2].min()]
    )
    return ObjectState(
        name=name,
        role="shelf",
        size_m=SIZE_M,
        position_in_world_m=tuple(centre),
        quaternion_wxyz_in_world=tuple(matrix_to_quaternion(rotation)),
        upright_axis=2,
    )


def _problem(scene: SceneState, layout: str, cost: str = "success") -> PlanningProblem:
    planning = planning_scene(scene, 32, layout)
    count = len(scene.objects)
    goal = GoalParticles(
        planning.object_particles, torch.zeros(count, dtype=torch.bool), torch.ones(count, dtype=torch.bool)
    )
    return PlanningProblem(
        None, None, None, planning, goal, SHELF, cost=cost, max_tilt_deg=10.0, in_shelf_margin_m=0.01
    )


SCENES = [
    (_box("a", y_in_shelf=-0.1), _box("b", y_in_shelf=0.1, tilt_deg=9.0)),
    (_box("a", tilt_deg=25.0, yaw_deg=20), _box("b", y_in_shelf=0.15, tilt_deg=3.0)),  # b's corners stick out
    (
        _box("a", x_in_shelf=0.02, tilt_deg=12.0, about="y"),
        _box("b", x_in_shelf=0.3),
    ),  # a tips forwards, b too deep
]


@pytest.mark.parametrize("layout", ["corners", "uniform"])
@pytest.mark.parametrize("objects", SCENES)
def test_tilt_and_protrusion_are_the_success_checks(objects, layout):
    scene = SceneState(objects=objects, fixtures=(), shelf=SHELF, gripper=GRIPPER, time_s=0.0)
    problem = _problem(scene, layout)
    tilt_deg, protrusion_m = object_outcomes(problem.scene.object_particles[None].double(), problem)
    report = check_success(scene, max_tilt_deg=10.0, in_shelf_margin_m=0.01)
    assert tilt_deg[0].tolist() == pytest.approx([v.tilt_deg for v in report.objects], abs=0.01)
    assert protrusion_m[0].tolist() == pytest.approx([v.protrusion_m for v in report.objects], abs=1e-4)
    violation = float(success_violation(tilt_deg, protrusion_m, problem)[0])
    assert (violation == 0.0) is report.success


def test_success_cost_ranks_a_success_below_any_failure():
    def scene(*objects):
        return SceneState(objects=objects, fixtures=(), shelf=SHELF, gripper=GRIPPER, time_s=0.0)

    goal_scene = scene(_box("a", y_in_shelf=-0.1), _box("b", y_in_shelf=0.1))
    outcomes = [
        scene(_box("a", y_in_shelf=-0.06), _box("b", y_in_shelf=0.1)),  # upright, a 40 mm off its goal
        scene(_box("a", y_in_shelf=-0.1, tilt_deg=12.0), _box("b", y_in_shelf=0.1)),  # a 2 deg too tilted
        scene(
            _box("a", y_in_shelf=-0.1), _box("b", y_in_shelf=0.1, x_in_shelf=0.14)
        ),  # b 7 mm beyond the back
    ]
    planning = planning_scene(goal_scene, 32, "corners")
    goal = GoalParticles(
        planning.object_particles, torch.ones(2, dtype=torch.bool), torch.ones(2, dtype=torch.bool)
    )
    problem = PlanningProblem(None, None, None, planning, goal, SHELF, cost="success")
    particles = torch.stack([planning_scene(o, 32, "corners").object_particles for o in outcomes]).double()
    verdicts = [check_success(o, max_tilt_deg=10.0, in_shelf_margin_m=0.01).success for o in outcomes]
    assert verdicts == [True, False, True]
    # The keyframe cost prefers the tilted failure to the success 40 mm off its goal ...
    keyframe = keyframe_costs(particles, problem)
    assert float(keyframe[1]) < float(keyframe[0])
    # ... the success cost puts both successes first, the nearer one best.
    costs = outcome_costs(particles, problem)
    assert torch.argsort(costs).tolist() == [2, 0, 1]
    assert float(costs[1]) - float(keyframe[1]) == pytest.approx(
        0.2, abs=0.01
    )  # 2 deg over a 10 deg threshold
    keyframe_problem = PlanningProblem(None, None, None, planning, goal, SHELF, cost="keyframe")
    assert torch.equal(outcome_costs(particles, keyframe_problem), keyframe)
