"""The simulated arm's press: the grip site's error scaled along the way, across it, and in rotation."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from executive.backends.sim.cell import SimCell
from executive.backends.sim.robot import SimRobot, _quat_to_rotation
from executive.config.loading import load_cell
from skills.robot import GripperCommand, KeyPoseSettings


@pytest.fixture(scope="module")
def robot():
    with SimCell(load_cell("cell_configs/shelf_035.yaml"), 0) as sim:
        yield SimRobot(sim)


def _offset_setpoint(robot):
    """A setpoint 3 cm along +x and 2 cm along +z of the grip site, turned 0.1 rad about x from
    its orientation; the segment runs along +x. Returns the grip site's position and rotation."""
    state = robot.sim.gripper_state()
    current = np.array(state.position_in_world_m)
    current_rotation = _quat_to_rotation(state.quaternion_wxyz_in_world)
    robot._segment_start_m = current.copy()
    robot._setpoint_position = current + np.array([0.03, 0.0, 0.02])
    robot._setpoint_rotation = Rotation.from_rotvec([0.1, 0.0, 0.0]) * current_rotation
    return current, current_rotation


def test_with_every_gain_at_one_the_setpoint_itself_is_commanded(robot):
    _offset_setpoint(robot)
    settings = KeyPoseSettings("slide", GripperCommand.CLOSE)
    position, rotation = robot._pressed_setpoint(settings, robot._setpoint_position + [0.1, 0.0, 0.0])
    assert position is robot._setpoint_position and rotation is None


def test_a_press_scales_the_error_along_its_way_and_across_it_separately(robot):
    current, _ = _offset_setpoint(robot)
    target = current + np.array([0.2, 0.0, 0.0])
    isotropic, _ = robot._pressed_setpoint(KeyPoseSettings("slide", GripperCommand.CLOSE, gain=2.0), target)
    np.testing.assert_allclose(isotropic - current, [0.06, 0.0, 0.04], atol=1e-12)
    along, rotation = robot._pressed_setpoint(
        KeyPoseSettings("slide", GripperCommand.CLOSE, gain=2.0, cross_gain=1.0), target
    )
    np.testing.assert_allclose(along - current, [0.06, 0.0, 0.02], atol=1e-12)
    assert rotation is None


def test_a_rotation_gain_scales_the_orientation_error_about_the_same_axis(robot):
    _, current_rotation = _offset_setpoint(robot)
    _, rotation = robot._pressed_setpoint(
        KeyPoseSettings("slide", GripperCommand.CLOSE, rotation_gain=3.0), robot._setpoint_position
    )
    np.testing.assert_allclose((rotation * current_rotation.inv()).as_rotvec(), [0.3, 0.0, 0.0], atol=1e-9)
