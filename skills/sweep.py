"""Sweep: push the leaning objects' feet towards the wall they lean on, so they stand up.

Parameters (physical): ``y_m``, the start offset along the shelf width from the shelf centre
(shelf frame); ``h_m``, the grip site's height above the board while sweeping; ``d_m``, the
sliding distance towards the wall the objects lean on; ``theta_deg``, the gripper's tilt
about the shelf's depth axis (positive tips the fingers towards that wall).

The gripper enters from above in the free space beside the objects (fingers closed and
lined up along the shelf's depth, the gripper's narrow side across the slot), tilts in free
space above the shelf, descends, slides, lifts out and retreats in front of the shelf.
"""

from __future__ import annotations

import torch

from skills.context import SkillContext
from skills.primitive import (
    DOWN_FINGERS_ALONG_X_WXYZ,
    KeyPoseBatch,
    KeyPoseSettings,
    Primitive,
    press,
    stack_poses,
    via,
)
from skills.robot import GripperCommand
from skills.rotations import quaternion_about_axis, quaternion_multiply

CLEARANCE_ABOVE_OBJECTS_M = 0.07  # grip site above the tallest object when entering/leaving
RETREAT_M = 0.15  # ends in front of the shelf, so the posture reset that follows is short


class Sweep(Primitive):
    """The sweep primitive."""

    name = "sweep"
    free_motion_poses = 2
    specs = (
        KeyPoseSettings(
            "above",
            GripperCommand.CLOSE,
            max_speed_m_s=0.35,
            timeout_s=4.0,
            tolerance_m=0.015,
            must_rest=False,
        ),
        KeyPoseSettings("enter", GripperCommand.CLOSE, max_speed_m_s=0.15, timeout_s=2.5, required=False),
        press("sweep", GripperCommand.CLOSE, max_speed_m_s=0.08, gain=1.2, timeout_s=3.0),
        via("lift", GripperCommand.CLOSE, max_speed_m_s=0.25, timeout_s=2.5, required=False),
        via("retreat", GripperCommand.CLOSE, max_speed_m_s=0.3, timeout_s=3.0, required=False),
    )

    def key_poses(self, context: SkillContext, parameters: torch.Tensor) -> KeyPoseBatch:
        y, h, d, theta_deg = parameters.unbind(-1)
        s = context.lean_sign
        x_mid = torch.full_like(y, 0.0) + context.shelf_depth_m / 2
        clear = torch.full_like(y, 0.0) + context.tallest_top_m + CLEARANCE_ABOVE_OBJECTS_M
        y_end = y - s * d

        def point(py, pz):
            return context.shelf_to_world(torch.stack([x_mid, py, pz], dim=-1))

        # Tilt about the shelf's x axis: positive theta tips the fingers towards the lean wall.
        tilt = quaternion_about_axis("x", -s * torch.deg2rad(theta_deg))
        shelf_yaw = quaternion_about_axis("z", context.shelf_yaw_rad)
        orientation = quaternion_multiply(shelf_yaw, quaternion_multiply(tilt, DOWN_FINGERS_ALONG_X_WXYZ))
        retreat = context.shelf_to_world(
            torch.stack([torch.full_like(y, -RETREAT_M), torch.zeros_like(y), clear], dim=-1)
        )
        positions = [point(y, clear), point(y, h), point(y_end, h), point(y_end, clear), retreat]
        return stack_poses(positions, [orientation] * 5)
