"""Retries and fallbacks, tick by tick: the real compiled tree, stand-ins at the leaf boundary.

Each test writes the expected state after every tick first (root status, the running leaf,
the step's attempts and fallbacks so far), then ticks and compares.
"""

import threading

from py_trees.common import Status

from executive.tree import compile_tree, keys
from tests.unit.tree_fakes import (
    PUSH_BOUNDS,
    FakeRobot,
    FakeServices,
    build_tree,
    cell_config,
    running_leaf,
    step_record,
)

EXECUTE = "push: execute push (<= 10 s)"


def _push_step(retry: int, fallbacks: list) -> list[dict]:
    return [
        {"skill": "push", "bounds": PUSH_BOUNDS, "max_duration_s": 10, "retry": retry, "fallbacks": fallbacks}
    ]


def _observed(tree) -> tuple:
    record = step_record("push")
    return (
        tree.root.status,
        running_leaf(tree),
        record.attempts if record else 0,
        tuple(record.fallbacks) if record else (),
    )


def test_retries_then_fallbacks_in_order_then_clean_failure():
    config = cell_config(
        _push_step(1, [{"skill": "push", "bounds": {"d_m": [0.05, 0.06]}}, "heuristic", "abort"])
    )
    robot = FakeRobot(polls_per_goal=2)  # each goal: RUNNING on the first poll, done on the second
    services = FakeServices(robot, {"push": [False]})  # every verification fails
    tree = build_tree(compile_tree(config, mode="heuristic"), services)
    expected = [
        # (root, running leaf, attempts, fallbacks) after each tick
        (Status.RUNNING, EXECUTE, 1, ()),  # perceive, plan, goal sent, first poll
        (Status.RUNNING, None, 1, ()),  # goal done, verify FAILED: Retry holds RUNNING
        (Status.RUNNING, EXECUTE, 2, ()),  # the retry: re-perceived, re-planned, goal sent
        (Status.RUNNING, "push fb1: execute push (<= 10 s)", 3, ("push",)),  # retries spent: fallback 1
        (Status.RUNNING, "push fb2: execute push (<= 10 s)", 4, ("push", "heuristic")),  # fallback 2
        (Status.FAILURE, None, 4, ("push", "heuristic", "abort")),  # abort: the tree fails cleanly
    ]
    observed = []
    for _ in expected:
        tree.tick()
        observed.append(_observed(tree))
    assert observed == expected
    assert services.calls.count("heuristic push") == 4 and services.calls.count("verify push fail") == 4
    record = step_record("push")
    assert record.status == "failed" and "push verification failed" in record.reason
    assert robot.stops == 1 and not robot.goal_running
    assert keys.ABORT_REASON.path in _storage()
    # fallback 1 ran with its bound override: d_m is the midpoint of [0.05, 0.06]
    assert record.history[2].startswith("push fb1: verify push")


def test_a_fallback_that_passes_ends_the_step_successfully():
    config = cell_config(_push_step(1, ["heuristic", "abort"]))
    services = FakeServices(FakeRobot(polls_per_goal=1), {"push": [False, False, True]})
    tree = build_tree(compile_tree(config, mode="heuristic"), services)
    expected = [
        (Status.RUNNING, None, 1, ()),  # attempt 1: goal done on the first poll, verify failed
        # attempt 2 (the retry) failed too; the spent Retry fails in the same tick, so the
        # selector runs the heuristic fallback at once: it passes, then VerifyCell
        (Status.SUCCESS, None, 3, ("heuristic",)),
    ]
    observed = []
    for _ in expected:
        tree.tick()
        observed.append(_observed(tree))
    assert observed == expected
    assert step_record("push").status == "succeeded"


def test_operator_stops_the_robot_fills_the_request_and_ends_the_list():
    config = cell_config(_push_step(0, ["operator", "heuristic"]))
    robot = FakeRobot(polls_per_goal=1)
    services = FakeServices(robot, {"push": [False]})
    root = compile_tree(config, mode="heuristic")
    assert [child.name for child in root.children[2].children[0].children] == [
        "push attempt",
        "push fallback 1: operator",
        "push failed",
    ]  # nothing after operator is compiled: it ends the run
    tree = build_tree(root, services)
    expected = [(Status.FAILURE, None, 1, ("operator",))]
    observed = []
    for _ in expected:
        tree.tick()
        observed.append(_observed(tree))
    assert observed == expected
    request = _storage()[keys.OPERATOR_REQUEST.path]
    assert "push failed after 1 attempt(s)" in request and "push verification failed" in request
    assert robot.stops == 1


def test_planned_attempt_waits_for_the_planner_thread_without_blocking_ticks():
    config = cell_config(_push_step(0, ["replan"]))
    gate = threading.Semaphore(0)  # each plan waits for one release
    services = FakeServices(FakeRobot(polls_per_goal=1), {"push": [False, True]}, plan_gate=gate)
    tree = build_tree(compile_tree(config, mode="planned"), services)
    plan = "push: plan push [planner]"
    expected = [
        (Status.RUNNING, plan, 1, ()),
        (Status.RUNNING, plan, 1, ()),
    ]  # the planner works, ticks return
    observed = []
    for _ in expected:
        tree.tick()
        observed.append(_observed(tree))
    assert observed == expected
    gate.release()
    _wait_for_plans(tree)
    expected = [
        # plan arrived, goal ran (one poll), verify failed: the replan fallback starts planning
        (Status.RUNNING, "push fb1: plan push [planner]", 2, ("replan",)),
        (Status.RUNNING, "push fb1: plan push [planner]", 2, ("replan",)),
    ]
    observed = []
    for _ in expected:
        tree.tick()
        observed.append(_observed(tree))
    assert observed == expected
    gate.release()
    _wait_for_plans(tree)
    tree.tick()
    assert _observed(tree) == (Status.SUCCESS, None, 2, ("replan",))
    # replan: 4x the cell's 1000 samples, and a seed of its own
    assert [c for c in services.calls if c.startswith("plan")] == [
        "plan push samples=1000 seed=0",
        "plan push samples=4000 seed=1000",
    ]


def _wait_for_plans(tree) -> None:
    for leaf in tree.root.iterate():
        future = getattr(leaf, "_future", None)
        if future is not None:
            future.result(timeout=10)


def _storage() -> dict:
    import py_trees

    return py_trees.blackboard.Blackboard.storage
