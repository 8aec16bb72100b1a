"""The paper's "heuristic" baseline: hand-tuned parameters plus simple geometric rules.

A person tuned these values on ``shelf_035.yaml`` only (seeds 0-4, by watching runs; the
record is in ``benchmarks/README.md``); the rules adapt them to the perceived scene: where
the free space starts, how long and thick the item is. They are clipped into the cell's
bounds, so a heuristic never leaves the space a planner searches.
"""

from __future__ import annotations

from skills.context import REQUIRED_OVERHANG_M, SkillContext
from skills.parameter_spaces import ParameterSpace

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
PUSH_START_GAP_M = 0.02  # start this far behind the item's end face
PUSH_TARGET_OVERHANG_M = REQUIRED_OVERHANG_M + 0.025  # aim past the minimum the grasp needs
TRANSPORT_RELEASE_HEIGHT_M = 0.015
GRIPPER_HALF_THICKNESS_M = 0.012  # closed fingers' half thickness across the sweep direction
OPEN_FINGER_HALF_SPREAD_M = 0.055  # each open finger pad this far from the grip site
NARROW_ITEM_MARGIN_M = 0.02  # items narrower than the spread minus this slip between the fingers


def _clip(space: ParameterSpace, values: dict[str, float]) -> dict[str, float]:
    return {name: min(max(values[name], low), high) for name, low, high in space.bounds}


def heuristic_parameters(skill: str, context: SkillContext, space: ParameterSpace) -> dict[str, float]:
    """Heuristic parameters of ``skill`` for the perceived ``context``, within bounds."""
    s = float(context.lean_sign)
    if skill == "sweep":
        room = s * (float(context.free_end_m) - float(context.free_start_m))
        clearance = min(SWEEP_START_CLEARANCE_M, max(SWEEP_MIN_START_CLEARANCE_M, room - SWEEP_WRIST_ROOM_M))
        start = float(context.free_start_m) + s * clearance
        wall = -s * float(context.shelf_width_m) / 2
        upright_edge = wall + s * float(context.stack_thickness_m)
        target = upright_edge + s * (GRIPPER_HALF_THICKNESS_M - SWEEP_OVERTRAVEL_M)
        values = {
            "y_m": start,
            "h_m": SWEEP_HEIGHT_M,
            "d_m": max(0.0, s * (start - target)),
            "theta_deg": SWEEP_TILT_DEG,
        }
    elif skill == "push":
        item_length = float(context.item_size_m[1])
        end_face_y = float(context.item_center_in_world_m[1]) + item_length / 2
        current_overhang = end_face_y - float(context.table_edge_y_m)
        distance = PUSH_START_GAP_M + max(0.0, PUSH_TARGET_OVERHANG_M - current_overhang)
        # A narrow item (the Clorox bottle) fits between the open fingers: push it with one.
        narrow = float(context.item_size_m[0]) < 2 * OPEN_FINGER_HALF_SPREAD_M - NARROW_ITEM_MARGIN_M
        x_start = OPEN_FINGER_HALF_SPREAD_M if narrow else 0.0
        values = {"x_m": x_start, "y_m": -(item_length / 2 + PUSH_START_GAP_M), "d_m": distance}
    elif skill == "transport":
        slot_centre = (float(context.free_start_m) + float(context.free_end_m)) / 2
        values = {"y_m": slot_centre, "h_m": TRANSPORT_RELEASE_HEIGHT_M, "d_m": 0.0, "theta_deg": 0.0}
    else:
        raise ValueError(f"unknown skill {skill!r}")
    return _clip(space, values)
