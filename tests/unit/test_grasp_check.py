"""A grasp holds something unless the fingers closed on nothing, whatever the item's shape."""

from types import SimpleNamespace

import pytest
import torch

from skills.execution import SkillExecution
from skills.parameter_spaces import ParameterSpace
from skills.robot import RobotState
from tests.unit.tree_fakes import PUSH_BOUNDS

BOTTLE_M = torch.tensor([0.065, 0.255, 0.055], dtype=torch.float64)  # a jug on its side: 55 mm, a 20 mm neck


class GapRobot:
    home_posture_rad = (0.0,) * 7

    def __init__(self, gap_m: float, closed_m: float | None):
        self.gap_m, self.closed_m = gap_m, closed_m

    def state(self) -> RobotState:
        return RobotState(
            (0.0, 0.0, 1.0),
            (1.0, 0.0, 0.0, 0.0),
            self.gap_m,
            (0.0,) * 7,
            0.0,
            closed_fingerpad_distance_m=self.closed_m,
        )


def _holds_nothing(gap_m: float, closed_m: float | None) -> bool:
    execution = SkillExecution(
        GapRobot(gap_m, closed_m),
        SimpleNamespace(),
        ParameterSpace.from_bounds("push", PUSH_BOUNDS),
        {"x_m": 0.0, "y_m": -0.15, "d_m": 0.05},
        perceive=lambda: None,
        context_of=lambda scene: None,
        timeout_s=30.0,
    )
    execution.context = SimpleNamespace(item_size_m=BOTTLE_M)
    return execution._holds_nothing()


@pytest.mark.parametrize(
    ("gap_m", "closed_m", "empty"),
    [
        (0.033, 0.0146, False),  # the bottle held by its neck: something is in the hand
        (0.070, 0.0146, False),  # held by its body
        (0.016, 0.0146, True),  # closed on nothing
        (0.033, None, True),  # a robot that does not say: the box rule, thickness less the margin
        (0.052, None, False),
    ],
)
def test_the_fingers_hold_nothing_only_when_closed_as_on_nothing(gap_m, closed_m, empty):
    assert _holds_nothing(gap_m, closed_m) is empty
