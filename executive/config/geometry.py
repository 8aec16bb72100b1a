"""Cell geometry from the cell file, shared by the backends and perception wiring.

The calibrated pinhole model of each camera, the shelf's pose and inner volume, and what
lifting needs of the cell: computed from the validated config only, so a simulated
camera, a real one and the vision pipeline all agree on the same numbers.
"""

from __future__ import annotations

import math

from executive.config.schema import CameraConfig, CellConfig
from perception.camera_model import Intrinsics, PinholeCamera
from perception.pipeline import CellGeometry
from skills.scene import ShelfGeometry


def camera_model(config: CameraConfig) -> PinholeCamera:
    """The calibrated pinhole model of a cell camera (intrinsics from fov unless given)."""
    width, height = config.resolution_px
    if config.intrinsics is None:
        intrinsics = Intrinsics.from_fov(width, height, config.fov_y_deg)
    else:
        given = config.intrinsics
        intrinsics = Intrinsics(given.fx_px, given.fy_px, given.cx_px, given.cy_px, width, height)
    distortion = config.distortion or (0.0, 0.0, 0.0, 0.0, 0.0)
    return PinholeCamera.from_look_at(
        config.position_in_world_m, config.look_at_in_world_m, intrinsics, distortion
    )


def shelf_geometry(config: CellConfig) -> ShelfGeometry:
    """The shelf's pose and inner volume from the cell file."""
    shelf = config.shelf
    return ShelfGeometry(
        position_in_world_m=tuple(shelf.pose.position_in_world_m),
        yaw_rad=math.radians(shelf.pose.yaw_deg),
        width_m=shelf.width_m,
        depth_m=shelf.depth_m,
        inner_height_m=shelf.inner_height_m,
    )


def cell_geometry(config: CellConfig) -> CellGeometry:
    """What lifting needs from the cell: the table top and the shelf."""
    return CellGeometry(table_top_height_m=config.table.top_height_m, shelf=shelf_geometry(config))
