"""Typed robot faults: a recoverable one backs the arm out and fails the attempt (the cell's
fallbacks take over); an unrecoverable one stops the tree for the operator."""

import py_trees
from py_trees.common import Status

from executive.tree import compile_tree, keys
from skills.execution import BACK_OUT_MAX_CLEARS, ExecutionState, SkillExecution
from skills.parameter_spaces import ParameterSpace
from skills.robot import (
    FaultKind,
    GoalState,
    GoalStatus,
    GripperCommand,
    KeyPose,
    KeyPoseSettings,
    MotionGoal,
    RobotState,
    fault_kind_of,
)
from tests.unit.tree_fakes import PUSH_BOUNDS, FakeRobot, FakeServices, build_tree, cell_config, running_leaf


def test_fault_kinds_say_who_handles_them():
    assert {kind for kind in FaultKind if kind.recoverable} == {
        FaultKind.FIXTURE_CONTACT,
        FaultKind.DROPPED_ITEM,
        FaultKind.MISSED_GRASP,
    }
    assert fault_kind_of("fixture_contact") is FaultKind.FIXTURE_CONTACT
    assert fault_kind_of(None) is FaultKind.CONTROLLER  # a fault without a kind: the safe reading
    assert fault_kind_of("gremlins") is FaultKind.CONTROLLER


class FaultingRobot:
    """Runs motion goals pose by pose (one poll per pose); faults at ``fault_at`` of the first
    goal with ``kind``, and on the first pose of each of the first ``faults_in_back_out``
    goals after it (with ``back_out_kind``, ``kind`` when None)."""

    home_posture_rad = (0.0,) * 7

    def __init__(
        self,
        fault_at: int,
        kind: FaultKind,
        faults_in_back_out: int = 0,
        back_out_kind: FaultKind | None = None,
    ):
        self.fault_at, self.kind, self.faults_in_back_out = fault_at, kind, faults_in_back_out
        self.back_out_kind = back_out_kind or kind
        self.fault: str | None = None
        self.fault_kind: str | None = None
        self.goals: list[MotionGoal] = []
        self.time_s = 0.0
        self.cleared = 0
        self._status: GoalStatus | None = None
        self._index = 0

    def send_goal(self, goal) -> str:
        if self.fault is not None:
            raise RuntimeError(f"robot fault: {self.fault}")
        self.goals.append(goal)
        self._index = 0
        self._status = GoalStatus(f"goal-{len(self.goals)}", GoalState.RUNNING, 0, 0.0)
        return self._status.goal_id

    def poll(self) -> GoalStatus:
        if self._status.state is not GoalState.RUNNING:
            return self._status
        self.time_s += 0.05
        goal = self.goals[-1]
        first = len(self.goals) == 1 and self._index == self.fault_at
        again = 2 <= len(self.goals) <= 1 + self.faults_in_back_out and self._index == 0
        if first or again:
            kind = self.kind if first else self.back_out_kind
            self.fault, self.fault_kind = "arm link 4 hit shelf_wall_left", kind.value
            self._status = GoalStatus(
                self._status.goal_id, GoalState.FAILED, self._index, 0.0, reason=self.fault
            )
            return self._status
        self._index += 1
        if self._index == len(goal.key_poses):
            self._status = GoalStatus(self._status.goal_id, GoalState.SUCCEEDED, self._index, 0.0)
        else:
            self._status = GoalStatus(self._status.goal_id, GoalState.RUNNING, self._index, 0.0)
        return self._status

    def cancel(self) -> None:
        if self._status is not None and self._status.state is GoalState.RUNNING:
            self._status = GoalStatus(self._status.goal_id, GoalState.CANCELED, self._index, 0.0)

    def stop(self) -> None:
        self.cancel()

    def clear_fault(self) -> None:
        self.cleared += 1
        self.fault = self.fault_kind = None

    def state(self) -> RobotState:
        return RobotState(
            (0.0, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0), 0.08, (0.0,) * 7, self.time_s, self.fault, self.fault_kind
        )


class FourPosePrimitive:
    labels = ("above", "down", "push", "lift")

    def motion_goal(self, context, parameters, names, *, timeout_s, stop=None, first=None) -> MotionGoal:
        heights = (1.2, 1.0, 1.0, 1.2)  # above, down into the shelf, push, lift out
        poses = tuple(
            KeyPose((0.1 * i, 0.0, z), (1.0, 0.0, 0.0, 0.0), KeyPoseSettings(label, GripperCommand.CLOSE))
            for i, (label, z) in enumerate(zip(self.labels, heights, strict=True))
        )
        return MotionGoal(poses, timeout_s)


def _execute(robot) -> SkillExecution:
    execution = SkillExecution(
        robot,
        FourPosePrimitive(),
        ParameterSpace.from_bounds("push", PUSH_BOUNDS),
        {"x_m": 0.0, "y_m": -0.15, "d_m": 0.05},
        perceive=lambda: None,
        context_of=lambda scene: None,
        timeout_s=30.0,
        reset_posture=False,
        settle=False,
    )
    execution.run_to_end()
    return execution


def test_a_recoverable_fault_backs_out_the_way_it_came_and_fails_the_attempt():
    robot = FaultingRobot(fault_at=2, kind=FaultKind.FIXTURE_CONTACT)  # faults on the way to "push"
    execution = _execute(robot)
    assert execution.state is ExecutionState.FAILED
    assert robot.cleared == 1 and robot.fault is None
    back_out = robot.goals[-1]  # the arm stopped at (0, 0, 1.0), inside: straight up, then back to "above"
    assert [pose.label for pose in back_out.key_poses] == ["back out: up", "back out: above"]
    assert [pose.position_in_world_m for pose in back_out.key_poses] == [(0.0, 0.0, 1.2), (0.0, 0.0, 1.2)]
    assert all(pose.gripper is GripperCommand.CLOSE for pose in back_out.key_poses)  # keeps what it holds
    assert execution.record.fault is FaultKind.FIXTURE_CONTACT and execution.record.backed_out is True
    assert (
        "fixture_contact" in execution.record.reason
        and "backed out along the approach" in execution.record.reason
    )


def test_an_unrecoverable_fault_stops_at_once_and_stays_set():
    robot = FaultingRobot(fault_at=2, kind=FaultKind.EMERGENCY_STOP)
    execution = _execute(robot)
    assert execution.state is ExecutionState.FAILED and len(robot.goals) == 1
    assert robot.cleared == 0 and robot.fault is not None
    assert execution.record.fault is FaultKind.EMERGENCY_STOP and execution.record.backed_out is None


def test_a_graze_while_backing_out_is_cleared_and_the_way_back_goes_on():
    robot = FaultingRobot(fault_at=3, kind=FaultKind.FIXTURE_CONTACT, faults_in_back_out=1)
    execution = _execute(robot)
    first_back_out, second = robot.goals[1], robot.goals[2]
    assert len(robot.goals) == 3 and robot.cleared == 2 and robot.fault is None
    assert second.key_poses == first_back_out.key_poses  # it faulted on the first pose: all again
    assert execution.state is ExecutionState.FAILED and execution.record.backed_out is True
    assert execution.record.back_out_clears == 1
    assert "backed out along the approach (touched again 1 time(s), cleared)" in execution.record.reason


def test_a_back_out_that_keeps_faulting_is_left_for_the_operator():
    robot = FaultingRobot(fault_at=3, kind=FaultKind.FIXTURE_CONTACT, faults_in_back_out=10)
    execution = _execute(robot)
    assert len(robot.goals) == 2 + BACK_OUT_MAX_CLEARS and robot.cleared == 1 + BACK_OUT_MAX_CLEARS
    assert robot.fault is not None and execution.record.backed_out is False
    assert execution.record.back_out_clears == BACK_OUT_MAX_CLEARS
    assert execution.state is ExecutionState.FAILED and "backing out failed" in execution.record.reason


def test_an_unrecoverable_fault_while_backing_out_is_not_cleared():
    robot = FaultingRobot(
        fault_at=3,
        kind=FaultKind.FIXTURE_CONTACT,
        faults_in_back_out=1,
        back_out_kind=FaultKind.EMERGENCY_STOP,
    )
    execution = _execute(robot)
    assert len(robot.goals) == 2 and robot.cleared == 1 and robot.fault is not None
    assert execution.record.fault is FaultKind.EMERGENCY_STOP and execution.record.backed_out is False
    assert "backing out failed" in execution.record.reason


class KindedFakeRobot(FakeRobot):
    fault_kind: str | None = None

    def state(self) -> RobotState:
        return RobotState(
            (0.0, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0), 0.08, (0.0,) * 7, self.time_s, self.fault, self.fault_kind
        )


def test_the_guard_leaves_a_recoverable_fault_one_tick_to_the_skill():
    robot = KindedFakeRobot(polls_per_goal=None)
    config = cell_config([{"skill": "push", "bounds": PUSH_BOUNDS, "max_duration_s": 10}])
    tree = build_tree(compile_tree(config, mode="heuristic"), FakeServices(robot))
    tree.tick()
    robot.fault, robot.fault_kind = "arm link 4 hit shelf_wall_left", FaultKind.FIXTURE_CONTACT.value
    tree.tick()  # the skill's execution would clear it within this tick; this fake's does not
    assert (tree.root.status, running_leaf(tree)) == (Status.RUNNING, "push: execute push (<= 10 s)")
    tree.tick()  # still set a tick later: nobody handles it, the tree stops
    assert tree.root.status == Status.FAILURE
    storage = py_trees.blackboard.Blackboard.storage
    assert storage[keys.STOP_REASON.path] == "robot fault: arm link 4 hit shelf_wall_left"
