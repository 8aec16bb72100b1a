"""After its last key pose a skill waits, holding still, until the scene stops moving."""

import pytest

from skills.execution import SETTLE_MAX_S, SETTLE_STEP_S, ExecutionState, SkillExecution
from skills.parameter_spaces import ParameterSpace
from skills.scene import ObjectState
from tests.unit.tree_fakes import PUSH_BOUNDS, FakeRobot, OnePosePrimitive, empty_scene


class SlidingScene:
    """A scene whose one object moves 5 mm per look for ``moving_looks`` looks, then rests."""

    def __init__(self, moving_looks: int):
        self.moving_looks = moving_looks
        self.looks = 0

    def __call__(self):
        self.looks += 1
        y = 0.005 * min(self.looks, self.moving_looks)
        box = ObjectState("box", "shelf", (0.1, 0.04, 0.25), (0.0, y, 0.9), (1.0, 0.0, 0.0, 0.0), 2)
        base = empty_scene(0.0)
        return type(base)((box,), (), base.shelf, None, 0.0)


def _run(perceive, settle=True, timeout_s=30.0):
    robot = FakeRobot(polls_per_goal=int(round(SETTLE_STEP_S / 0.05)), poll_s=0.05)
    execution = SkillExecution(
        robot,
        OnePosePrimitive(),
        ParameterSpace.from_bounds("push", PUSH_BOUNDS),
        {"x_m": 0.0, "y_m": -0.15, "d_m": 0.05},
        perceive=perceive,
        context_of=lambda scene: None,
        timeout_s=timeout_s,
        reset_posture=False,
        settle=settle,
    )
    assert execution.run_to_end() is ExecutionState.SUCCEEDED
    return execution, robot


def test_it_ends_once_two_looks_agree():
    perceive = SlidingScene(moving_looks=4)
    execution, robot = _run(perceive)
    # Look 1 is start()'s; looks 2-4 still see it move, look 5 sees it where look 4 did.
    assert execution.record.settled is True
    assert perceive.looks == 5
    assert execution.record.settle_s == pytest.approx(3 * SETTLE_STEP_S)
    assert robot.goals_sent == 1 + 3  # the key poses, then one hold between two looks


def test_a_scene_that_keeps_moving_ends_after_the_limit_unsettled():
    execution, _ = _run(SlidingScene(moving_looks=1000))
    assert execution.record.settled is False
    assert SETTLE_MAX_S <= execution.record.settle_s < SETTLE_MAX_S + SETTLE_STEP_S + 1e-9


def test_without_settling_it_ends_at_the_last_key_pose():
    perceive = SlidingScene(moving_looks=4)
    execution, robot = _run(perceive, settle=False)
    assert execution.record.settled is None and robot.goals_sent == 1 and perceive.looks == 1


def test_t_skl_ends_a_long_settle_as_succeeded():
    """Once settling, T_skl ends the wait, not the skill: the motion was done (the tree then
    leaves the settling execution to this bound, ExecuteSkill)."""
    execution, _ = _run(SlidingScene(moving_looks=1000), timeout_s=1.0)  # motion 0.25 s, settling 3 s
    assert execution.record.settled is False and execution.record.duration_s == pytest.approx(1.05, abs=0.06)
