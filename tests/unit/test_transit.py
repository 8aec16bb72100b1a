"""The way to the first key pose: straight where it is clear, over the shelf objects where not."""

import math

import numpy as np
import pytest

from skills.execution import ExecutionState, SkillExecution, way_meets_objects
from skills.geometry.rotations import matrix_to_quaternion, rotation_about
from skills.parameter_spaces import ParameterSpace
from skills.robot import (
    GoalState,
    GoalStatus,
    GripperCommand,
    KeyPose,
    KeyPoseSettings,
    MotionGoal,
    RobotState,
)
from skills.scene import ObjectState, SceneState, ShelfGeometry
from tests.unit.tree_fakes import PUSH_BOUNDS

SHELF = ShelfGeometry(
    position_in_world_m=(0.0, -0.05, 0.81), yaw_rad=0.0, width_m=0.35, depth_m=0.25, inner_height_m=0.40
)
HOME_M = (0.0, 0.0, 1.0)  # where the fake arm's grip site is after the posture reset
FIRST_M = (0.3, 0.0, 1.2)  # the first key pose: 0.3 m on, 0.2 m up


def _box(position_m, role="shelf", size_m=(0.06, 0.06, 0.1), yaw_deg=0.0) -> ObjectState:
    return ObjectState(
        name=f"{role}_{position_m}",
        role=role,
        size_m=size_m,
        position_in_world_m=position_m,
        quaternion_wxyz_in_world=tuple(matrix_to_quaternion(rotation_about("z", math.radians(yaw_deg)))),
        upright_axis=2,
    )


def _scene(*objects) -> SceneState:
    return SceneState(objects=tuple(objects), fixtures=(), shelf=SHELF, gripper=None, time_s=0.0)


IN_THE_WAY = _box((0.15, 0.0, 1.05))  # its top at 1.10 m: the straight line passes there at 1.10 m


def test_a_shelf_object_on_the_straight_line_is_in_the_way_and_one_beside_it_is_not():
    assert way_meets_objects(np.array(HOME_M), np.array(FIRST_M), _scene(IN_THE_WAY))
    assert not way_meets_objects(np.array(HOME_M), np.array(FIRST_M), _scene(_box((0.15, 0.2, 1.05))))
    # the item is not a shelf object: the way to a grasp ends at it by design
    assert not way_meets_objects(
        np.array(HOME_M), np.array(FIRST_M), _scene(_box((0.15, 0.0, 1.05), role="item"))
    )
    # the box's own frame counts: a long box turned across the way reaches it
    long_box = _box((0.15, 0.12, 1.05), size_m=(0.02, 0.3, 0.1))
    assert not way_meets_objects(
        np.array(HOME_M), np.array(FIRST_M), _scene(_box((0.15, 0.12, 1.05), size_m=(0.3, 0.02, 0.1)))
    )
    assert way_meets_objects(np.array(HOME_M), np.array(FIRST_M), _scene(long_box))


class StepRobot:
    """Posture goals finish at once; motion goals one key pose per poll."""

    home_posture_rad = (0.0,) * 7

    def __init__(self):
        self.goals, self.time_s, self._status, self._index = [], 0.0, None, 0

    def send_goal(self, goal) -> str:
        self.goals.append(goal)
        self._index = 0
        self._status = GoalStatus(f"goal-{len(self.goals)}", GoalState.RUNNING, 0, 0.0)
        return self._status.goal_id

    def poll(self) -> GoalStatus:
        if self._status.state is not GoalState.RUNNING:
            return self._status
        self.time_s += 0.05
        goal = self.goals[-1]
        self._index += 1
        done = not isinstance(goal, MotionGoal) or self._index == len(goal.key_poses)
        self._status = GoalStatus(
            self._status.goal_id, GoalState.SUCCEEDED if done else GoalState.RUNNING, self._index, 0.0
        )
        return self._status

    def cancel(self) -> None:
        pass

    def state(self) -> RobotState:
        return RobotState(HOME_M, (1.0, 0.0, 0.0, 0.0), 0.08, (0.0,) * 7, self.time_s, None, None)


class TwoPosePrimitive:
    def motion_goal(self, context, parameters, names, *, timeout_s, stop=None, first=None) -> MotionGoal:
        poses = (
            KeyPose(FIRST_M, (1.0, 0.0, 0.0, 0.0), KeyPoseSettings("above", GripperCommand.CLOSE)),
            KeyPose((0.3, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0), KeyPoseSettings("down", GripperCommand.CLOSE)),
        )
        return MotionGoal(poses[:stop], timeout_s)


def _run(scene: SceneState) -> tuple[SkillExecution, StepRobot]:
    robot = StepRobot()
    execution = SkillExecution(
        robot,
        TwoPosePrimitive(),
        ParameterSpace.from_bounds("push", PUSH_BOUNDS),
        {"x_m": 0.0, "y_m": -0.15, "d_m": 0.05},
        perceive=lambda: scene,
        context_of=lambda scene: None,
        timeout_s=30.0,
        reset_posture=True,
        settle=False,
    )
    execution.run_to_end()
    return execution, robot


def test_with_a_shelf_object_in_the_way_the_arm_rises_first_then_goes_over():
    execution, robot = _run(_scene(IN_THE_WAY))
    assert execution.state is ExecutionState.SUCCEEDED
    posture, transit, key_poses = robot.goals
    assert [pose.label for pose in transit.key_poses] == ["transit: up"]
    assert transit.key_poses[0].position_in_world_m == (0.0, 0.0, 1.2)  # straight up from where it is
    assert not transit.key_poses[0].settings.required
    assert [pose.label for pose in key_poses.key_poses] == ["above", "down"]
    assert [pose.label for pose in execution.record.key_poses] == ["above", "down"]  # not a key pose
    assert execution.record.rose_m == pytest.approx(0.2)


def test_a_clear_way_goes_straight():
    execution, robot = _run(_scene(_box((0.15, 0.25, 1.05))))
    assert execution.state is ExecutionState.SUCCEEDED
    assert len(robot.goals) == 2 and execution.record.rose_m is None
