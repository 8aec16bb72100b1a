"""Push: slide the flat item along its long axis so that it overhangs the table edge.

Parameters (physical): ``x_m`` and ``y_m``, the push's start relative to the item's centre
along the item's own x (along the edge) and y (its long axis, towards the edge) axes;
``d_m``, the push distance along the long axis.

The gripper points down with its open fingers spread along the item's x axis, so it touches
the item's end face at two points (which also straightens a small yaw), at a height that
scales with the item's thickness. Key poses: above the start, down to it, push (a gain
above 1 on this segment overcomes the friction load), back off, lift.

Heuristic: start just behind the item's end face and push until it overhangs a little past
what the transport's grasp needs (a narrow item is pushed with one finger). Checks: the
item's overhang past the table edge and whether it reaches the grasp's need.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import torch

from skills.context import REQUIRED_OVERHANG_M, SkillContext
from skills.geometry.batched_rotations import quaternion_about_axis, quaternion_multiply
from skills.parameter_spaces import ParameterSpec
from skills.primitive import (
    KeyPoseBatch,
    KeyPoseSettings,
    Primitive,
    PrimitiveLimits,
    down_fingers_along_x_wxyz,
    press,
    stack_poses,
    via,
)
from skills.robot import GripperCommand
from skills.scene import SceneState

APPROACH_HEIGHT_M = 0.08  # above the push height, for the approach and the lift
MIN_PUSH_HEIGHT_M = 0.025  # grip site above the table: the fingertips reach ~8 mm lower
BACK_OFF_M = 0.03

# The heuristic (tuned on shelf_035.yaml seeds 0-4 by watching runs; benchmarks/README.md).
PUSH_START_GAP_M = 0.02  # start this far behind the item's end face
PUSH_TARGET_OVERHANG_M = REQUIRED_OVERHANG_M + 0.025  # aim past the minimum the grasp needs
OPEN_FINGER_HALF_SPREAD_M = 0.055  # each open finger pad this far from the grip site
NARROW_ITEM_MARGIN_M = 0.02  # items narrower than the spread minus this slip between the fingers


def item_overhang_m(scene: SceneState, table_edge_y_m: float) -> float:
    """How far the item's furthest point lies past the table edge (negative: inside)."""
    corners = scene.object("item").corners_in_world_m()
    return float(corners[:, 1].max() - table_edge_y_m)


class Push(Primitive):
    """The push primitive."""

    name = "push"
    free_motion_poses = 2
    parameters = (
        ParameterSpec("x_m", -0.20, 0.20, "push start x relative to the item centre"),
        ParameterSpec("y_m", -0.30, 0.30, "push start y relative to the item centre"),
        ParameterSpec("d_m", 0.0, 0.25, "push distance towards the table edge"),
    )
    verify_label = "item graspable"
    keeps_shelf_objects = True  # push must leave every shelf object where it is
    item_goal = "shift"  # the demonstration's displacement: the same overhang
    specs = (
        via("above", GripperCommand.OPEN, max_speed_m_s=0.35, timeout_s=4.0),
        KeyPoseSettings("down", GripperCommand.OPEN, max_speed_m_s=0.2, tolerance_m=0.01, timeout_s=2.0),
        press("push", GripperCommand.OPEN, max_speed_m_s=0.1, gain=1.3, timeout_s=2.0),
        via("back_off", GripperCommand.OPEN, max_speed_m_s=0.2, timeout_s=1.5, required=False),
        via("lift", GripperCommand.OPEN, max_speed_m_s=0.3, timeout_s=2.0, required=False),
    )

    def key_poses(self, context: SkillContext, parameters: torch.Tensor) -> KeyPoseBatch:
        import torch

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
        orientation = quaternion_multiply(quaternion_about_axis("z", yaw), down_fingers_along_x_wxyz())[None]
        lift = up * APPROACH_HEIGHT_M
        positions = [start + lift, start, end, back, back + lift]
        return stack_poses(positions, [orientation] * len(positions))

    def heuristic_values(self, context: SkillContext) -> dict[str, float]:
        item_length = float(context.item_size_m[1])
        end_face_y = float(context.item_center_in_world_m[1]) + item_length / 2
        current_overhang = end_face_y - float(context.table_edge_y_m)
        distance = PUSH_START_GAP_M + max(0.0, PUSH_TARGET_OVERHANG_M - current_overhang)
        # A narrow item (the Clorox bottle) fits between the open fingers: push it with one.
        narrow = float(context.item_size_m[0]) < 2 * OPEN_FINGER_HALF_SPREAD_M - NARROW_ITEM_MARGIN_M
        x_start = OPEN_FINGER_HALF_SPREAD_M if narrow else 0.0
        return {"x_m": x_start, "y_m": -(item_length / 2 + PUSH_START_GAP_M), "d_m": distance}

    def checks(self, before: SceneState, after: SceneState, limits: PrimitiveLimits) -> dict[str, Any]:
        """The item's overhang past the table edge and whether it reaches the grasp's need."""
        overhang = item_overhang_m(after, limits.table_edge_y_m)
        return {
            "overhang_m": round(overhang, 4),
            "required_overhang_m": REQUIRED_OVERHANG_M,
            "graspable": overhang >= REQUIRED_OVERHANG_M,
        }

    def verify(self, checks: dict[str, Any], limits: PrimitiveLimits) -> tuple[bool, str]:
        """Passes when the overhang is enough to grasp (``graspable``)."""
        return bool(checks["graspable"]), (
            f"overhang {checks['overhang_m'] * 1000:.0f} mm (needs {checks['required_overhang_m'] * 1000:.0f})"
        )
