"""The simulated arm's posture reset goes the way each joint's range allows."""

import math

import mujoco
import numpy as np
import pytest

from executive.backends.sim.cell import SimCell
from executive.backends.sim.robot import SimRobot
from executive.config.loading import load_cell
from skills.robot import GoalState, PostureGoal


@pytest.mark.parametrize("joint_4_deg", [-60.0, -100.0])
def test_a_posture_reset_brings_a_limited_joint_back_from_more_than_half_a_turn_away(joint_4_deg):
    """Joint 4 (limited to +-152.4 deg) folded to -100 deg is 208 deg from home's 108 deg:
    the short way round lies through its limit, so only the long way reaches home."""
    cell = load_cell("cell_configs/shelf_035.yaml")
    with SimCell(cell, 0) as sim:
        robot = SimRobot(sim)
        home_rad = np.array(robot.home_posture_rad)
        folded = home_rad.copy()
        folded[3] = math.radians(joint_4_deg)
        arm_qpos = sim.env.robots[0]._ref_joint_pos_indexes
        sim.data.qpos[arm_qpos] = folded
        sim.data.qvel[:] = 0.0
        mujoco.mj_forward(sim.model, sim.data)
        status = robot.run_to_end(PostureGoal(tuple(home_rad), timeout_s=4.0))
        reached_rad = np.array(robot.state().joint_positions_rad)
    assert status.state is GoalState.SUCCEEDED, status.reason
    assert np.degrees(np.abs(reached_rad - home_rad)).max() < 2.0
