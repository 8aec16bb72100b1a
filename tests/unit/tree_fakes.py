"""Stand-ins at the tree's leaf boundary: a scripted robot and scripted cell services.

The tree, its composites and its leaves are the real ones; only what a leaf asks of the
cell (:class:`executive.tree.services.TreeServices`) is replaced. Executions are real
:class:`skills.execution.SkillExecution` objects driving :class:`FakeRobot` through a
one-pose primitive, so goals, polls, timeouts and cancels go through the real code.
"""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any

import py_trees
import yaml

from executive.config.loading import parse_data
from executive.config.schema import CellConfig
from executive.success_check import SuccessReport
from executive.tree import keys
from executive.tree.records import PlannedParameters, SkillRequest
from skills.execution import SkillExecution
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
from skills.scene import SceneState, ShelfGeometry

ROOT = Path(__file__).resolve().parents[2]
POLL_S = 0.05  # robot time one poll advances


def cell_config(skills: list[dict[str, Any]]) -> CellConfig:
    """shelf_035's cell with its ``skills`` section replaced."""
    data = yaml.safe_load((ROOT / "cell_configs" / "shelf_035.yaml").read_text())
    data["skills"] = skills
    return parse_data(CellConfig, data)


PUSH_BOUNDS = {"x_m": [-0.05, 0.05], "y_m": [-0.20, -0.10], "d_m": [0.02, 0.12]}


class FakeRobot:
    """A robot whose goals take ``polls_per_goal`` polls (None: never end)."""

    home_posture_rad = (0.0,) * 7

    def __init__(self, polls_per_goal: int | None = 2, poll_s: float = POLL_S):
        self.polls_per_goal = polls_per_goal
        self.poll_s = poll_s
        self.time_s = 0.0
        self.fault: str | None = None
        self.goals_sent = 0
        self.cancels = 0
        self.stops = 0
        self._status: GoalStatus | None = None
        self._polls = 0

    def send_goal(self, goal) -> str:
        if self._status is not None and self._status.state is GoalState.RUNNING:
            raise RuntimeError("a goal is still running")
        if self.fault is not None:
            raise RuntimeError(f"robot fault: {self.fault}")
        self.goals_sent += 1
        self._polls = 0
        self._status = GoalStatus(f"goal-{self.goals_sent}", GoalState.RUNNING, 0, 0.0)
        return self._status.goal_id

    def poll(self) -> GoalStatus:
        assert self._status is not None
        if self._status.state is GoalState.RUNNING:
            self.time_s += self.poll_s
            self._polls += 1
            if self.polls_per_goal is not None and self._polls >= self.polls_per_goal:
                self._status = GoalStatus(
                    self._status.goal_id, GoalState.SUCCEEDED, 0, self._polls * self.poll_s
                )
        return self._status

    def cancel(self) -> None:
        if self._status is not None and self._status.state is GoalState.RUNNING:
            self.cancels += 1
            self._status = GoalStatus(self._status.goal_id, GoalState.CANCELED, 0, 0.0, reason="canceled")

    def state(self) -> RobotState:
        return RobotState((0.0, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0), 0.08, (0.0,) * 7, self.time_s, self.fault)

    def stop(self) -> None:
        self.stops += 1
        self.cancel()

    def clear_fault(self) -> None:
        self.fault = None

    @property
    def goal_running(self) -> bool:
        return self._status is not None and self._status.state is GoalState.RUNNING


class OnePosePrimitive:
    """A primitive with one key pose (no phase 2)."""

    def motion_goal(self, context, parameters, names, *, timeout_s, stop=None, first=None) -> MotionGoal:
        pose = KeyPose((0.0, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0), KeyPoseSettings("target", GripperCommand.OPEN))
        return MotionGoal((pose,), timeout_s)


def empty_scene(time_s: float) -> SceneState:
    return SceneState((), (), ShelfGeometry((0.0, 0.0, 0.8), 0.0, 0.35, 0.25, 0.4), None, time_s)


class FakeServices:
    """Scripted :class:`~executive.tree.services.TreeServices`.

    Args:
        robot: The robot executions drive.
        verdicts: Per skill, the verification results in order (the last one repeats).
        cell_success: What VerifyCell finds.
        plan_gate: If given, each plan waits for one release of it (tests release it).
    """

    seed = 0

    def __init__(
        self,
        robot: FakeRobot,
        verdicts: dict[str, list[bool]] | None = None,
        *,
        cell_success: bool = True,
        plan_gate: threading.Semaphore | None = None,
    ):
        self.robot = robot
        self.verdicts = {skill: list(values) for skill, values in (verdicts or {}).items()}
        self.cell_success = cell_success
        self.plan_gate = plan_gate
        self.outside: list[str] = []
        self.calls: list[str] = []
        self.plans_started = 0

    def perceive(self) -> SceneState:
        return empty_scene(self.robot.time_s)

    def monitor_scene(self) -> SceneState:
        return self.perceive()

    def _midpoint(self, request: SkillRequest) -> dict[str, float]:
        return {name: (low + high) / 2 for name, low, high in request.bounds}

    def heuristic(self, request: SkillRequest, scene: SceneState) -> PlannedParameters:
        self.calls.append(f"heuristic {request.skill}")
        return PlannedParameters(request.skill, "heuristic", self._midpoint(request))

    def plan(self, request: SkillRequest, scene: SceneState, seed: int) -> PlannedParameters:
        self.plans_started += 1
        self.calls.append(f"plan {request.skill} samples={request.budget.samples} seed={seed}")
        if self.plan_gate is not None:
            self.plan_gate.acquire(timeout=10)
        return PlannedParameters(
            request.skill,
            "planner",
            self._midpoint(request),
            cost=0.001,
            predicted_error_mm=5.0,
            plan_time_s=0.1,
            evaluated=10,
            optimizer="random_shooting",
        )

    def execution(self, request: SkillRequest, parameters: dict[str, float]) -> SkillExecution:
        self.calls.append(f"execute {request.skill}")
        return SkillExecution(
            self.robot,
            OnePosePrimitive(),
            ParameterSpace.from_bounds(request.skill, request.bounds_dict()),
            parameters,
            perceive=self.perceive,
            context_of=lambda scene: None,
            timeout_s=request.max_duration_s,
            reset_posture=False,
            settle=False,  # the tree tests count ticks; settling is tested in test_execution_settle
        )

    def checks(self, skill: str, before: SceneState, after: SceneState) -> dict[str, Any]:
        queue = self.verdicts.get(skill, [True])
        passed = queue.pop(0) if len(queue) > 1 else queue[0]
        self.calls.append(f"verify {skill} {'pass' if passed else 'fail'}")
        if skill == "sweep":
            return {
                "mean_tilt_before_deg": 30.0,
                "mean_tilt_after_deg": 5.0 if passed else 31.0,
                "worst_tilt_deg": 5.0 if passed else 31.0,
                "reduced_tilt": passed,
                "leaning": [] if passed else ["shelf_0"],
                "outside": [],
                "shelf_upright": passed,
            }
        if skill == "push":
            return {"overhang_m": 0.07 if passed else 0.01, "required_overhang_m": 0.045, "graspable": passed}
        return {
            "item_in_shelf": passed,
            "item_tilt_deg": 1.0,
            "item_upright": True,
            "released": True,
            "stowed": passed,
        }

    def achieved_error_mm(self, planned: PlannedParameters, after: SceneState) -> float | None:
        return 7.0 if planned.source == "planner" else None

    def check_cell(self, scene: SceneState) -> SuccessReport:
        return SuccessReport(success=self.cell_success, objects=())

    def robot_state(self) -> RobotState:
        return self.robot.state()

    def stop_robot(self) -> None:
        self.robot.stop()

    def objects_outside_workspace(self, scene: SceneState) -> list[str]:
        return list(self.outside)


def build_tree(root: py_trees.behaviour.Behaviour, services: FakeServices) -> py_trees.trees.BehaviourTree:
    """A fresh blackboard and a tree set up with ``services``."""
    keys.clear()
    tree = py_trees.trees.BehaviourTree(root)
    tree.setup(services=services)
    return tree


def node(root: py_trees.behaviour.Behaviour, name: str) -> py_trees.behaviour.Behaviour:
    """The node called ``name``."""
    found = [n for n in root.iterate() if n.name == name]
    assert len(found) == 1, f"{name!r}: {len(found)} nodes"
    return found[0]


def step_record(step: str):
    """The step's record on the blackboard (None before the step started)."""
    return py_trees.blackboard.Blackboard.storage.get(keys.STEP_RECORD.of(step).path)


def running_leaf(tree: py_trees.trees.BehaviourTree) -> str | None:
    """The name of the leaf running after the last tick."""
    tip = tree.tip()
    return (
        tip.name
        if tip is not None and tip.status == py_trees.common.Status.RUNNING and not tip.children
        else None
    )
