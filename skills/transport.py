"""Transport: grasp the overhanging item from the side, stand it up, insert it, release it.

Parameters (physical): ``y_m``, the insertion offset along the shelf width from the shelf
centre (shelf frame); ``h_m``, the height of the item's lower end above the board when it is
let go; ``d_m``, the sliding distance along the shelf after insertion (positive towards the
wall the objects lean on); ``theta_deg``, the item's tilt about the shelf's depth axis while
it is inserted (positive leans its top towards that wall, like the objects).

Phase 1 (key poses 0-4) grasps: the gripper comes from beyond the table edge, horizontal,
its fingers closing vertically on the overhang, yawed 20 deg towards the shelf (which keeps
the wrist off its joint limit); it closes by contact and friction only, and lifts. Phase 2
(key poses 5-13) depends on how the item hangs in the hand: the executor measures the hang
length after phase 1 and regenerates these poses with the same function. It raises the item
high enough to turn it upright in free space, enters the shelf through its open front above
the free slot, lowers, slides, opens the gripper and withdraws straight up, so it does not
drag the item back out, and retreats in front of the shelf.

Heuristic: insert over the middle of the free slot, upright, release just above the board,
no slide. Checks: the item inside the shelf, upright, and let go (not between the fingers).
"""

from __future__ import annotations

import functools
import math
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import torch

from skills.context import GRASP_DEPTH_M, SkillContext
from skills.geometry.batched_rotations import (
    quaternion_about_axis,
    quaternion_from_matrix_constant,
    quaternion_multiply,
    rotate_vector,
)
from skills.parameter_spaces import ParameterSpec
from skills.primitive import KeyPoseBatch, KeyPoseSettings, Primitive, PrimitiveLimits, stack_poses, via
from skills.robot import GripperCommand
from skills.scene import SceneState

APPROACH_YAW_RAD = math.radians(20.0)  # approach yawed towards the shelf: wrist off its limit
PREGRASP_DISTANCE_M = 0.05  # back along the approach axis before the grasp
APPROACH_HEIGHT_M = 0.15  # the gripper turns horizontal this far above the pregrasp pose
LIFT_M = 0.04  # first, slow lift off the table
TURN_CLEARANCE_M = 0.08  # item's far end above the table when turned upright
FRONT_GAP_M = 0.05  # in front of the shelf's opening before entering
ENTRY_CLEARANCE_M = 0.04  # item's lower end above its release height while entering
WITHDRAW_M = 0.12  # straight up after release
RETREAT_M = 0.10  # then back out in front of the shelf, so the next posture reset is short
PHASE_2_FIRST_POSE = 5
FINGER_CLEARANCE_M = 0.012  # a finger pad's thickness beside the item, across the slot
TRANSPORT_RELEASE_HEIGHT_M = 0.015  # the heuristic's release height of the item's lower end


@functools.cache
def side_grasp_wxyz() -> torch.Tensor:
    """The side grasp's gripper orientation (4,) (computed once; importing needs no torch)."""
    return quaternion_from_matrix_constant([[0, 0, 1], [-1, 0, 0], [0, -1, 0]])


"""Gripper horizontal pointing along world -y, fingers closing vertically."""


class Transport(Primitive):
    """The transport primitive."""

    name = "transport"
    parameters = (
        ParameterSpec("y_m", -0.20, 0.20, "insertion offset along the shelf from its centre"),
        ParameterSpec("h_m", 0.0, 0.30, "insertion height of the item's lower end above the board"),
        ParameterSpec("d_m", -0.20, 0.20, "sliding distance along the shelf after insertion"),
        ParameterSpec("theta_deg", -90.0, 90.0, "gripper rotation during insertion"),
    )
    verify_label = "item inside, <= {tilt:g} deg, released"
    keeps_shelf_objects = False  # they get the demonstration's poses
    item_goal = "place"  # into the free space, the demonstration's gap from the stack
    item_must_end_inside = True
    collection_prerequisites = ("push",)  # the grasp needs the push's overhang
    phase_2_first_pose = PHASE_2_FIRST_POSE
    free_motion_poses = 3
    parameter_free_poses = 7  # approach, pregrasp, grasp, close, lift, raise, turn: the item's pose only
    specs = (
        via("approach", GripperCommand.OPEN, max_speed_m_s=0.35, timeout_s=4.0),
        # NB: 0.07 rad, not the default 0.05: after some pushes the wrist settles ~2.9 deg off
        # this pose (OSC steady-state error) and the transport failed without ever grasping.
        KeyPoseSettings(
            "pregrasp",
            GripperCommand.OPEN,
            max_speed_m_s=0.35,
            timeout_s=4.0,
            tolerance_m=0.008,
            tolerance_rad=0.07,
        ),
        KeyPoseSettings("grasp", GripperCommand.OPEN, max_speed_m_s=0.08, timeout_s=3.0, tolerance_m=0.006),
        KeyPoseSettings(
            "close",
            GripperCommand.CLOSE,
            max_speed_m_s=0.05,
            timeout_s=2.0,
            required=False,
            wait_for_gripper=True,
        ),
        via("lift", GripperCommand.CLOSE, max_speed_m_s=0.06, timeout_s=2.0, required=False),
        via("raise", GripperCommand.CLOSE, max_speed_m_s=0.2, timeout_s=3.0),
        KeyPoseSettings(
            "turn",
            GripperCommand.CLOSE,
            max_speed_m_s=0.2,
            timeout_s=3.0,
            tolerance_m=0.02,
            tolerance_rad=0.08,
        ),
        via("front", GripperCommand.CLOSE, max_speed_m_s=0.2, timeout_s=4.0),
        KeyPoseSettings("insert", GripperCommand.CLOSE, max_speed_m_s=0.15, timeout_s=3.0, tolerance_m=0.015),
        KeyPoseSettings("lower", GripperCommand.CLOSE, max_speed_m_s=0.06, timeout_s=2.5, required=False),
        KeyPoseSettings("slide", GripperCommand.CLOSE, max_speed_m_s=0.05, timeout_s=2.5, required=False),
        KeyPoseSettings(
            "release",
            GripperCommand.OPEN,
            max_speed_m_s=0.05,
            timeout_s=1.5,
            required=False,
            wait_for_gripper=True,
        ),
        via("withdraw", GripperCommand.OPEN, max_speed_m_s=0.15, timeout_s=3.0, required=False),
        via("retreat", GripperCommand.OPEN, max_speed_m_s=0.3, timeout_s=3.0, required=False),
    )

    def key_poses(self, context: SkillContext, parameters: torch.Tensor) -> KeyPoseBatch:
        import torch

        y, h, d, theta_deg = parameters.unbind(-1)
        dtype = parameters.dtype
        s = context.lean_sign
        yaw = context.item_yaw_rad
        approach_yaw = torch.tensor(APPROACH_YAW_RAD, dtype=dtype)

        # Phase 1, world frame: the grasp point lies GRASP_DEPTH_M inside the item's +y end.
        towards_edge = torch.stack([-torch.sin(yaw), torch.cos(yaw), torch.zeros_like(yaw)])
        end_face = context.item_center_in_world_m + context.item_size_m[1] / 2 * towards_edge
        grasp = (end_face - GRASP_DEPTH_M * towards_edge)[None].expand(y.shape[0], 3)
        grasp_orientation = quaternion_multiply(
            quaternion_about_axis("z", yaw + approach_yaw), side_grasp_wxyz()
        )[None]
        approach_axis = rotate_vector(grasp_orientation, torch.tensor([0.0, 0.0, 1.0], dtype=dtype))
        pregrasp = grasp - PREGRASP_DISTANCE_M * approach_axis
        up = torch.tensor([0.0, 0.0, 1.0], dtype=dtype)
        lift = grasp + LIFT_M * up

        # Phase 2: upright, the item hangs hang_length_m below the grip site.
        hang = context.hang_length_m
        turn_height = context.table_top_m + hang + TURN_CLEARANCE_M
        raised = torch.stack([grasp[:, 0], grasp[:, 1], turn_height.expand(y.shape[0])], dim=-1)
        shelf_yaw = quaternion_about_axis("z", context.shelf_yaw_rad)
        upright = quaternion_multiply(
            shelf_yaw,
            quaternion_multiply(
                quaternion_about_axis("x", torch.tensor(math.pi / 2, dtype=dtype)),
                quaternion_multiply(quaternion_about_axis("z", approach_yaw), side_grasp_wxyz()),
            ),
        )[None]
        tilt = quaternion_about_axis("x", s * torch.deg2rad(theta_deg))
        tilted = quaternion_multiply(
            shelf_yaw, quaternion_multiply(tilt, quaternion_multiply(_inverse(shelf_yaw), upright))
        )

        x_front = -(context.item_size_m[0] / 2 + FRONT_GAP_M) + torch.zeros_like(y)
        x_mid = context.shelf_depth_m / 2 + torch.zeros_like(y)
        release_z = h + hang
        entry_z = release_z + ENTRY_CLEARANCE_M
        y_end = y - s * d

        def shelf_point(px, py, pz):
            import torch

            return context.shelf_to_world(torch.stack([px, py, pz], dim=-1))

        positions = [
            pregrasp + APPROACH_HEIGHT_M * up,
            pregrasp,
            grasp,
            grasp,
            lift,
            raised,
            raised,
            shelf_point(x_front, y, entry_z),
            shelf_point(x_mid, y, entry_z),
            shelf_point(x_mid, y, release_z),
            shelf_point(x_mid, y_end, release_z),
            shelf_point(x_mid, y_end, release_z),
            shelf_point(x_mid, y_end, release_z + WITHDRAW_M),
            shelf_point(x_front - RETREAT_M, torch.zeros_like(y), release_z + WITHDRAW_M),
        ]
        quaternions = [grasp_orientation] * 6 + [
            upright,
            upright,
            tilted,
            tilted,
            upright,
            upright,
            upright,
            upright,
        ]
        return stack_poses(positions, quaternions)

    def heuristic_values(self, context: SkillContext) -> dict[str, float]:
        slot_centre = (float(context.free_start_m) + float(context.free_end_m)) / 2
        return {"y_m": slot_centre, "h_m": TRANSPORT_RELEASE_HEIGHT_M, "d_m": 0.0, "theta_deg": 0.0}

    def scene_limits(self, context: SkillContext) -> dict[str, tuple[float, float]]:
        """The item goes in beside the objects, not onto them, and with its fingers clear of
        the free wall: its centre at least half its thickness plus ``FINGER_CLEARANCE_M``
        from the free space's start and from the free wall."""
        s = float(context.lean_sign)
        half = float(context.shelf_width_m) / 2
        room = float(context.item_size_m[2]) / 2 + FINGER_CLEARANCE_M
        low_u = s * float(context.free_start_m) + room  # u: y times the lean sign (see Sweep)
        high_u = half - room
        return {"y_m": (low_u, high_u) if s > 0 else (-high_u, -low_u)}

    def checks(self, before: SceneState, after: SceneState, limits: PrimitiveLimits) -> dict[str, Any]:
        """The item inside the shelf (within ``in_shelf_margin_m``), upright (within
        ``max_tilt_deg``) and let go (the fingers open wider than its thickness)."""
        item = after.object("item")
        protrusion = after.shelf.protrusion_m(item.corners_in_world_m())
        gripper = after.gripper
        released = gripper is None or gripper.fingerpad_distance_m > item.size_m[2] + 0.01
        return {
            "item_in_shelf": protrusion <= limits.in_shelf_margin_m,
            "item_tilt_deg": round(item.tilt_deg(), 2),
            "item_upright": item.tilt_deg() <= limits.max_tilt_deg,
            "released": released,
            "stowed": protrusion <= limits.in_shelf_margin_m
            and item.tilt_deg() <= limits.max_tilt_deg
            and released,
        }

    def verify(self, checks: dict[str, Any], limits: PrimitiveLimits) -> tuple[bool, str]:
        """Passes when the item is stowed: inside, upright and released (``stowed``)."""
        inside = "inside" if checks["item_in_shelf"] else "NOT inside"
        released = "released" if checks["released"] else "NOT released"
        return bool(checks["stowed"]), (
            f"item {inside}, tilt {checks['item_tilt_deg']:.1f} deg (max {limits.max_tilt_deg:g}), {released}"
        )


def _inverse(quaternion: torch.Tensor) -> torch.Tensor:
    import torch

    return quaternion * torch.tensor([1.0, -1.0, -1.0, -1.0], dtype=quaternion.dtype)
