"""The Execute and Plan leaves' timeouts and preemption, and the guards, tick by tick."""

import threading

import py_trees
from py_trees.common import Status

from executive.tree import compile_tree, keys
from tests.unit.tree_fakes import (
    PUSH_BOUNDS,
    FakeRobot,
    FakeServices,
    build_tree,
    cell_config,
    node,
    running_leaf,
    step_record,
)


def _config(max_duration_s: float = 10):
    return cell_config([{"skill": "push", "bounds": PUSH_BOUNDS, "max_duration_s": max_duration_s}])


def _storage() -> dict:
    return py_trees.blackboard.Blackboard.storage


def test_timeout_halts_the_execute_leaf_and_cancels_the_goal():
    robot = FakeRobot(polls_per_goal=None, poll_s=0.5)  # the goal never ends; 0.5 s robot time per poll
    tree = build_tree(compile_tree(_config(max_duration_s=1.2), mode="heuristic"), FakeServices(robot))
    execute = "push: execute push (<= 1.2 s)"
    expected = [
        (Status.RUNNING, execute),  # robot clock 0.5 s
        (Status.RUNNING, execute),  # 1.0 s
        (Status.FAILURE, None),  # 1.5 s > 1.2 s: goal canceled, leaf FAILURE, no retry configured
    ]
    observed = []
    for _ in expected:
        tree.tick()
        observed.append((tree.root.status, running_leaf(tree)))
    assert observed == expected
    assert robot.cancels == 1 and not robot.goal_running
    result = _storage()[keys.STEP_EXECUTION.of("push").path]
    assert result.outcome == "timed_out" and "max_duration_s 1.2 s" in result.reason
    assert "timed out" in step_record("push").reason


def test_preemption_cancels_the_robot_goal():
    robot = FakeRobot(polls_per_goal=None)
    tree = build_tree(compile_tree(_config(), mode="heuristic"), FakeServices(robot))
    execute = "push: execute push (<= 10 s)"
    expected = [(Status.RUNNING, execute), (Status.RUNNING, execute)]
    observed = []
    for _ in expected:
        tree.tick()
        observed.append((tree.root.status, running_leaf(tree)))
    assert observed == expected and robot.goal_running
    tree.root.stop(Status.INVALID)  # what the runner does on Ctrl-C / a stop request
    assert node(tree.root, execute).status == Status.INVALID
    assert robot.cancels == 1 and not robot.goal_running
    assert step_record("push").reason == f"interrupted during {execute}"


def test_preemption_while_planning_abandons_the_plan_and_sends_no_goal():
    gate = threading.Semaphore(0)
    robot = FakeRobot()
    services = FakeServices(robot, plan_gate=gate)
    tree = build_tree(compile_tree(_config(), mode="planned"), services)
    plan = "push: plan push [planner]"
    expected = [(Status.RUNNING, plan)]
    observed = []
    for _ in expected:
        tree.tick()
        observed.append((tree.root.status, running_leaf(tree)))
    assert observed == expected
    leaf = node(tree.root, plan)
    future = leaf._future
    tree.root.stop(Status.INVALID)
    assert leaf.status == Status.INVALID and leaf.feedback_message == "planning abandoned (preempted)"
    gate.release()
    future.result(timeout=10)  # the thread finishes on its own; its result is dropped
    assert robot.goals_sent == 0 and keys.STEP_PARAMETERS.of("push").path not in _storage()


def test_robot_fault_guard_stops_the_tree_and_the_running_goal():
    robot = FakeRobot(polls_per_goal=None)
    tree = build_tree(compile_tree(_config(), mode="heuristic"), FakeServices(robot))
    tree.tick()
    assert (tree.root.status, running_leaf(tree)) == (Status.RUNNING, "push: execute push (<= 10 s)")
    robot.fault = "arm link robot0_link_4 hit shelf_wall"
    tree.tick()
    assert (tree.root.status, running_leaf(tree)) == (Status.FAILURE, None)
    assert node(tree.root, "guard: robot fault").status == Status.FAILURE
    assert robot.cancels == 1 and robot.stops == 1
    assert _storage()[keys.STOP_REASON.path] == "robot fault: arm link robot0_link_4 hit shelf_wall"


def test_workspace_guard_stops_the_tree_when_an_object_leaves():
    robot = FakeRobot(polls_per_goal=None)
    services = FakeServices(robot)
    tree = build_tree(compile_tree(_config(), mode="heuristic"), services)
    tree.tick()
    services.outside = ["item"]
    tree.tick()
    assert tree.root.status == Status.FAILURE and robot.cancels == 1
    assert _storage()[keys.STOP_REASON.path] == "object(s) left the workspace: item"


def test_bad_parameters_fail_the_attempt_before_the_robot_moves():
    class OutOfBounds(FakeServices):
        def heuristic(self, request, scene):
            planned = super().heuristic(request, scene)
            return type(planned)(planned.skill, planned.source, {**planned.parameters, "d_m": 5.0})

    robot = FakeRobot()
    tree = build_tree(compile_tree(_config(), mode="heuristic"), OutOfBounds(robot))
    tree.tick()
    assert tree.root.status == Status.FAILURE and robot.goals_sent == 0
    assert "could not start" in step_record("push").reason


def test_abandoned_plan_threads_are_waited_for_before_exit():
    import threading

    from executive.tree.skill_leaves import start_in_thread, wait_for_abandoned_plans

    release = threading.Event()
    future = start_in_thread(lambda: release.wait(5) and "done", name="plan test")
    assert wait_for_abandoned_plans(timeout_s=0.05) == 1  # still running: waited, not finished
    release.set()
    assert future.result(timeout=5) == "done"
    assert wait_for_abandoned_plans(timeout_s=1.0) == 0
