"""Push: slide the flat item along its long axis so that it overhangs the table edge.

Parameters (physical): ``x_m`` and ``y_m``, the push's start relative to the item's centre
along the item's own x (along the edge) and y (its long axis, towards the edge) axes;
``d_m``, the push distance along the long axis.

The gripper points down with its open fingers spread along the item's x axis, so it touches
the item's end face at two points (which also straightens a small yaw), at a height that
scales with the item's thickness. Key poses: above the start, down to it, push (a gain
above 1 on this segment overcomes the friction load), back off, lift.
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

APPROACH_HEIGHT_M = 0.08  # above the push height, for the approach and the lift
MIN_PUSH_HEIGHT_M = 0.025  # grip site above the table: the fingertips reach ~8 mm lower
BACK_OFF_M = 0.03


class Push(Primitive):
    """The push primitive."""

    name = "push"
    free_motion_poses = 2
    specs = (
        via("above", GripperCommand.OPEN, max_speed_m_s=0.35, timeout_s=4.0),
        KeyPoseSettings("down", GripperCommand.OPEN, max_speed_m_s=0.2, tolerance_m=0.01, timeout_s=2.0),
        press("push", GripperCommand.OPEN, max_speed_m_s=0.1, gain=1.3, timeout_s=2.0),
        via("back_off", GripperCommand.OPEN, max_speed_m_s=0.2, timeout_s=1.5, required=False),
        via("lift", GripperCommand.OPEN, max_speed_m_s=0.3, timeout_s=2.0, required=False),
    )

    def key_poses(self, context: SkillContext, parameters: torch.Tensor) -> KeyPoseBatch:
        x, y, d = parameters.unbind(-1)
        yaw = context.item_yaw_rad
        # The item's axes in the world: along_edge (its x) and towards_edge (its long y).
        towards_edge = torch.stack([-torch.sin(yaw), torch.cos(yaw), torch.zeros_like(yaw)])
        along_edge = torch.stack([torch.cos(yaw), torch.sin(yaw), torch.zeros_like(yaw)])
        height = torch.clamp(context.item_size_m[2] / 2, min=MIN_PUSH_HEIGHT_M)
        up = torch.tensor([0.0, 0.0, 1.0], dtype=parameters.dtype)
        base = context.item_center_in_world_m.clone()
        base = torch.stack([base[0], base[1], context.table_top_m + height])
        start = base + x[:, None] * along_edge + y[:, None] * towards_edge
        end = start + d[:, None] * towards_edge
        back = end - BACK_OFF_M * towards_edge
        orientation = quaternion_multiply(quaternion_about_axis("z", yaw), DOWN_FINGERS_ALONG_X_WXYZ)[None]
        lift = up * APPROACH_HEIGHT_M
        positions = [start + lift, start, end, back, back + lift]
        return stack_poses(positions, [orientation] * len(positions))
