"""What a primitive needs to know about the scene, as torch tensors.

A :class:`SkillContext` is computed from a perceived :class:`~skills.scene.SceneState` and
the cell's fixed geometry. Key-pose generation reads only the context and the parameters,
so the same function serves execution (one parameter vector) and planning (a batch).

Shelf-frame conventions (see :mod:`skills.scene`); ``lean_sign`` is +1 when the shelf objects
lean towards the shelf's -y wall (the free space is on the +y side), -1 otherwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import torch

from skills.scene import SceneState, lean_sign_of

GRASP_DEPTH_M = 0.03  # how far the finger pads reach past the item's end face
REQUIRED_OVERHANG_M = 0.045  # grasp depth plus 15 mm so the lower finger clears the table edge


@dataclass(frozen=True)
class SkillContext:
    """Scene quantities of one decision (all float64 tensors, scalars unless noted).

    Attributes:
        shelf_origin_in_world_m: Shelf frame origin, shape (3,).
        shelf_yaw_rad: Shelf frame yaw.
        shelf_width_m: Inner width.
        shelf_depth_m: Inner depth.
        lean_sign: +1 if the objects lean towards the shelf's -y wall, else -1.
        tallest_top_m: Highest point of any shelf object above the board.
        stack_thickness_m: Sum of the shelf objects' thicknesses (their width when upright).
        free_start_m: Shelf-frame y where the free space begins (the objects' side).
        free_end_m: Shelf-frame y where the free space ends (the free wall's inner face).
        item_center_in_world_m: Centre of the table item, shape (3,).
        item_yaw_rad: Yaw of the item's long axis from world +y.
        item_size_m: Item extent along its own x (along the edge), y (long), z (thin), (3,).
        table_top_m: Height of the table top.
        table_edge_y_m: World y of the table edge the item lies at.
        hang_length_m: Distance from the grip site down to the item's far end once it is
            grasped and turned upright (nominal before the grasp, measured after it).
    """

    shelf_origin_in_world_m: torch.Tensor
    shelf_yaw_rad: torch.Tensor
    shelf_width_m: torch.Tensor
    shelf_depth_m: torch.Tensor
    lean_sign: torch.Tensor
    tallest_top_m: torch.Tensor
    stack_thickness_m: torch.Tensor
    free_start_m: torch.Tensor
    free_end_m: torch.Tensor
    item_center_in_world_m: torch.Tensor
    item_yaw_rad: torch.Tensor
    item_size_m: torch.Tensor
    table_top_m: torch.Tensor
    table_edge_y_m: torch.Tensor
    hang_length_m: torch.Tensor

    def shelf_to_world(self, points_in_shelf_m: torch.Tensor) -> torch.Tensor:
        """Shelf-frame points (..., 3) to world frame."""
        import torch

        c, s = torch.cos(self.shelf_yaw_rad), torch.sin(self.shelf_yaw_rad)
        x, y, z = points_in_shelf_m.unbind(-1)
        return torch.stack([c * x - s * y, s * x + c * y, z], dim=-1) + self.shelf_origin_in_world_m

    def with_hang_length(self, hang_length_m: float) -> SkillContext:
        """A copy with a measured hang length (after the grasp)."""
        import torch

        values = dict(self.__dict__)
        values["hang_length_m"] = torch.tensor(float(hang_length_m), dtype=torch.float64)
        return SkillContext(**values)


def _scalar(value: float) -> torch.Tensor:
    import torch

    return torch.tensor(float(value), dtype=torch.float64)


def context_from_scene(
    scene: SceneState, *, table_top_m: float, table_edge_y_m: float, lean_sign: float | None = None
) -> SkillContext:
    """Builds the context of a decision from a perceived scene.

    Args:
        scene: The perceived scene (shelf objects and the item).
        table_top_m: Height of the table top (fixed cell geometry).
        table_edge_y_m: World y of the table edge the item lies at.
        lean_sign: The side already decided (:func:`skills.scene.lean_sign_of` with the run's
            earlier decision); None decides it from ``scene`` alone.
    """
    import torch

    shelf = scene.shelf
    shelf_objects = [obj for obj in scene.objects if obj.role == "shelf"]
    item = next(obj for obj in scene.objects if obj.role == "item")
    half_width = shelf.width_m / 2

    tops, low_ys, high_ys = [], [], []
    for obj in shelf_objects:
        corners = shelf.to_shelf_frame(obj.corners_in_world_m())
        tops.append(corners[:, 2].max())
        low_ys.append(corners[:, 1].min())
        high_ys.append(corners[:, 1].max())
    lean_sign = lean_sign_of(scene) if lean_sign is None else float(lean_sign)
    if shelf_objects:
        free_start = max(high_ys) if lean_sign > 0 else min(low_ys)
    else:
        free_start = -half_width if lean_sign > 0 else half_width
    free_end = half_width if lean_sign > 0 else -half_width

    rotation = item.rotation_in_world()
    long_axis = rotation[:, 1]
    item_yaw = math.atan2(-long_axis[0], long_axis[1])
    item_yaw = (item_yaw + math.pi / 2) % math.pi - math.pi / 2  # the long axis has no head
    return SkillContext(
        shelf_origin_in_world_m=torch.tensor(shelf.position_in_world_m, dtype=torch.float64),
        shelf_yaw_rad=_scalar(shelf.yaw_rad),
        shelf_width_m=_scalar(shelf.width_m),
        shelf_depth_m=_scalar(shelf.depth_m),
        lean_sign=_scalar(lean_sign),
        tallest_top_m=_scalar(max(tops) if tops else 0.0),
        stack_thickness_m=_scalar(sum(obj.size_m[1] for obj in shelf_objects)),
        free_start_m=_scalar(free_start),
        free_end_m=_scalar(free_end),
        item_center_in_world_m=torch.tensor(item.position_in_world_m, dtype=torch.float64),
        item_yaw_rad=_scalar(item_yaw),
        item_size_m=torch.tensor(item.size_m, dtype=torch.float64),
        table_top_m=_scalar(table_top_m),
        table_edge_y_m=_scalar(table_edge_y_m),
        hang_length_m=_scalar(item.size_m[1] - GRASP_DEPTH_M),
    )
