"""Sweep: push the leaning objects' feet towards the wall they lean on, so they stand up.

Parameters (physical): ``y_m``, the start offset along the shelf width from the shelf centre
(shelf frame); ``h_m``, the grip site's height above the board while sweeping; ``d_m``, the
sliding distance towards the wall the objects lean on; ``theta_deg``, the gripper's tilt
about the shelf's depth axis (positive tips the fingers towards that wall).

The gripper enters from above in the free space beside the objects (fingers closed and
lined up along the shelf's depth, the gripper's narrow side across the slot), tilts in free
space above the shelf, descends, slides, lifts out and retreats in front of the shelf.

Heuristic: start a little into the free space beside the objects, sweep low on their feet,
tipped slightly towards the lean wall, and stop just short of where the upright stack ends.
Checks: the shelf objects' tilt before and after, and whether every one of them now stands
within the cell's ``max_tilt_deg`` and inside the shelf.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import torch

from skills.context import SkillContext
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

CLEARANCE_ABOVE_OBJECTS_M = 0.07  # grip site above the tallest object when entering/leaving
RETREAT_M = 0.15  # ends in front of the shelf, so the posture reset that follows is short

# The heuristic (tuned on shelf_035.yaml seeds 0-4 by watching runs; benchmarks/README.md).
SWEEP_HEIGHT_M = 0.05  # grip site above the board: low on the objects' feet
SWEEP_START_CLEARANCE_M = 0.04  # start this far into the free space from the objects ...
SWEEP_MIN_START_CLEARANCE_M = 0.02  # ... but closer in a narrow free space, never closer than this,
SWEEP_WRIST_ROOM_M = 0.035  # so that this much of the free space stays between start and free wall
# Fingers tipped 5 deg towards the lean wall: a vertical palm leaves the stack at 11-12 deg
# (the feet slide, the tops stay), 10 deg made the wrist hit the free wall on 5 of 10 seeds.
SWEEP_TILT_DEG = 5.0
# Stop 1 cm short of the upright stack: 2 cm short left ~10 deg, going all the way tipped
# the last object past upright on 3 of 10 seeds (shelf_035 seeds 0-9, benchmarks/README.md).
SWEEP_OVERTRAVEL_M = -0.01
# The slide presses on along its way only (error x 2 along, x 1 across) with the hand held
# stiffer in orientation (error x 3): a press of 1.2 in every direction stalled against the
# stack, leaning stacks ending their slide a median 26 mm short; 2 in every direction rolled
# the hand ~7 deg and put the wrist on the free wall. One heuristic sweep per tuning cell 0-99
# (benchmarks/bench_sweep_cells.py): upright 42 -> 52, robot faults 8 -> 6 (benchmarks/README.md).
SWEEP_PRESS_GAIN = 2.0
SWEEP_ROTATION_GAIN = 3.0
GRIPPER_HALF_THICKNESS_M = 0.012  # closed fingers' half thickness across the sweep direction


@functools.cache
def _turned_fingers_wxyz() -> torch.Tensor:
    """:func:`~skills.primitive.down_fingers_along_x_wxyz` turned half a turn about the tool's
    own (approach) axis, (4,)."""
    import torch

    half_turn = quaternion_about_axis("z", torch.tensor(torch.pi, dtype=torch.float64))
    return quaternion_multiply(down_fingers_along_x_wxyz(), half_turn)


def mean_shelf_tilt_deg(scene: SceneState) -> float:
    """Mean tilt of the shelf objects (deg)."""
    tilts = [obj.tilt_deg() for obj in scene.objects if obj.role == "shelf"]
    return float(np.mean(tilts)) if tilts else 0.0


class Sweep(Primitive):
    """The sweep primitive."""

    name = "sweep"
    free_motion_poses = 2
    parameters = (
        ParameterSpec("y_m", -0.20, 0.20, "start offset along the shelf from its centre"),
        ParameterSpec("h_m", 0.0, 0.30, "sweeping height above the shelf board"),
        ParameterSpec("d_m", 0.0, 0.35, "sliding distance along the shelf"),
        ParameterSpec("theta_deg", -90.0, 90.0, "gripper rotation during the sweep"),
    )
    verify_label = "shelf objects upright, <= {tilt:g} deg, inside"
    keeps_shelf_objects = False  # they get the demonstration's poses
    item_goal = "keep"  # the item stays on the table
    stands_shelf_objects_up = True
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
        press(
            "sweep",
            GripperCommand.CLOSE,
            max_speed_m_s=0.08,
            gain=SWEEP_PRESS_GAIN,
            cross_gain=1.0,
            rotation_gain=SWEEP_ROTATION_GAIN,
            timeout_s=3.0,
        ),
        via("lift", GripperCommand.CLOSE, max_speed_m_s=0.25, timeout_s=2.5, required=False),
        via("retreat", GripperCommand.CLOSE, max_speed_m_s=0.3, timeout_s=3.0, required=False),
    )

    def key_poses(self, context: SkillContext, parameters: torch.Tensor) -> KeyPoseBatch:
        import torch

        y, h, d, theta_deg = parameters.unbind(-1)
        s = context.lean_sign
        x_mid = torch.full_like(y, 0.0) + context.shelf_depth_m / 2
        clear = torch.full_like(y, 0.0) + context.tallest_top_m + CLEARANCE_ABOVE_OBJECTS_M
        y_end = y - s * d

        def point(py, pz):
            import torch

            return context.shelf_to_world(torch.stack([x_mid, py, pz], dim=-1))

        # Tilt about the shelf's x axis: positive theta tips the fingers towards the lean wall.
        tilt = quaternion_about_axis("x", -s * torch.deg2rad(theta_deg))
        shelf_yaw = quaternion_about_axis("z", context.shelf_yaw_rad)
        # The gripper is mirrored with the scene: for objects leaning on the +y wall it turns
        # half a turn about its own axis. The same fingers then meet the stack from the other
        # side; without the turn the arm stalls against the stack (on shelf_035's scenes
        # mirrored, every heuristic sweep stopped short with the objects at 15-17 deg).
        fingers = torch.where(s > 0, down_fingers_along_x_wxyz(), _turned_fingers_wxyz())
        orientation = quaternion_multiply(shelf_yaw, quaternion_multiply(tilt, fingers))
        retreat = context.shelf_to_world(
            torch.stack([torch.full_like(y, -RETREAT_M), torch.zeros_like(y), clear], dim=-1)
        )
        positions = [point(y, clear), point(y, h), point(y_end, h), point(y_end, clear), retreat]
        return stack_poses(positions, [orientation] * 5)

    def heuristic_values(self, context: SkillContext) -> dict[str, float]:
        s = float(context.lean_sign)
        room = s * (float(context.free_end_m) - float(context.free_start_m))
        clearance = min(SWEEP_START_CLEARANCE_M, max(SWEEP_MIN_START_CLEARANCE_M, room - SWEEP_WRIST_ROOM_M))
        start = float(context.free_start_m) + s * clearance
        wall = -s * float(context.shelf_width_m) / 2
        upright_edge = wall + s * float(context.stack_thickness_m)
        target = upright_edge + s * (GRIPPER_HALF_THICKNESS_M - SWEEP_OVERTRAVEL_M)
        return {
            "y_m": start,
            "h_m": SWEEP_HEIGHT_M,
            "d_m": max(0.0, s * (start - target)),
            "theta_deg": SWEEP_TILT_DEG,
        }

    def scene_limits(self, context: SkillContext) -> dict[str, tuple[float, float]]:
        """The start lies in the free space, at least ``SWEEP_MIN_START_CLEARANCE_M`` beyond
        the objects and ``SWEEP_WRIST_ROOM_M`` short of the free wall; the slide stops with
        the closed fingers short of the lean wall's inner face."""
        s = float(context.lean_sign)
        half = float(context.shelf_width_m) / 2
        # u: shelf-frame y times the lean sign, so the lean wall is at -half, the free wall at +half.
        low_u = s * float(context.free_start_m) + SWEEP_MIN_START_CLEARANCE_M
        high_u = half - SWEEP_WRIST_ROOM_M
        if low_u > high_u:  # a free space too narrow: as far from both as the walls allow
            low_u = high_u = min(
                max((low_u + high_u) / 2, -half + GRIPPER_HALF_THICKNESS_M), half - GRIPPER_HALF_THICKNESS_M
            )
        start = (low_u, high_u) if s > 0 else (-high_u, -low_u)
        longest_slide = high_u - (-half + GRIPPER_HALF_THICKNESS_M)
        return {"y_m": start, "d_m": (0.0, max(0.0, longest_slide))}

    def checks(self, before: SceneState, after: SceneState, limits: PrimitiveLimits) -> dict[str, Any]:
        """Mean shelf-object tilt before and after, the worst after, and whether every shelf
        object now stands within ``max_tilt_deg`` and inside the shelf (``shelf_upright``,
        the cell success check's part for the shelf objects)."""
        tilt_before, tilt_after = mean_shelf_tilt_deg(before), mean_shelf_tilt_deg(after)
        shelf_objects = [obj for obj in after.objects if obj.role == "shelf"]
        leaning = [obj.name for obj in shelf_objects if obj.tilt_deg() > limits.max_tilt_deg]
        outside = [
            obj.name
            for obj in shelf_objects
            if after.shelf.protrusion_m(obj.corners_in_world_m()) > limits.in_shelf_margin_m
        ]
        return {
            "mean_tilt_before_deg": round(tilt_before, 2),
            "mean_tilt_after_deg": round(tilt_after, 2),
            "worst_tilt_deg": round(max((obj.tilt_deg() for obj in shelf_objects), default=0.0), 2),
            "reduced_tilt": tilt_after < tilt_before,
            "leaning": leaning,
            "outside": outside,
            "shelf_upright": not leaning and not outside,
        }

    def verify(self, checks: dict[str, Any], limits: PrimitiveLimits) -> tuple[bool, str]:
        """Passes when every shelf object stands upright and inside (``shelf_upright``)."""
        problems = [f"{name} leaning" for name in checks["leaning"]]
        problems += [f"{name} outside" for name in checks["outside"]]
        return bool(checks["shelf_upright"]), (
            f"mean shelf tilt {checks['mean_tilt_before_deg']:.1f} -> {checks['mean_tilt_after_deg']:.1f} deg, "
            f"worst {checks['worst_tilt_deg']:.1f} (max {limits.max_tilt_deg:g})"
            + (f": {', '.join(problems)}" if problems else "")
        )
