"""Wiring the perception package to a cell: camera models, cell geometry, expected objects.

The executive's Perceive step (and ``executive perceive``) use these to turn a cell file
and its scene into the inputs :class:`perception.pipeline.PosePipeline` needs. The top
camera looks for the table item's top face; the side camera for each shelf object's front
face. Object sizes come from the scene's object list (what a warehouse system reports);
poses come from the images only.
"""

from __future__ import annotations

import math

import numpy as np

from executive.config.schema import CameraConfig, CellConfig
from perception.camera_model import Intrinsics, PinholeCamera
from perception.features import DEFAULT_CONTRAST_THRESHOLD
from perception.pipeline import CellGeometry, ObjectView
from skills.scene import ShelfGeometry

TABLE_CAMERA = "top"  # the camera over the table: finds the item (x, y, yaw)
SHELF_CAMERA = "side"  # the camera facing the shelf: finds the shelf objects (y, z, roll)

# SIFT contrast threshold per camera. NB: the shelf camera looks into the shelf's shaded
# inside: the shelf objects' front faces reach about half the brightness and half the
# grey-level spread of their head-on lit references (std 18-22 vs 37-41 grey levels,
# measured on seed 0 of setup_a/b/d/f and shelf_035), so OpenCV's 0.04 dropped most of
# their keypoints (the 2.8 cm book's spine kept 11-17 matches). 0.015 (below the 0.02 the
# contrast ratio alone gives, for the dimmest faces) was chosen on dev seeds 0-9 of every
# task cell from 0.04 / 0.02 / 0.015 / 0.01; the table camera's item is lit and keeps 0.04.
SIFT_CONTRAST_THRESHOLD = {TABLE_CAMERA: DEFAULT_CONTRAST_THRESHOLD, SHELF_CAMERA: 0.015}


def contrast_threshold(camera_name: str) -> float:
    """SIFT's contrast threshold for a cell camera (OpenCV's default for unknown names)."""
    return SIFT_CONTRAST_THRESHOLD.get(camera_name, DEFAULT_CONTRAST_THRESHOLD)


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


def object_views(
    objects: list[tuple[str, str, str, tuple[float, float, float], int]],
) -> dict[str, list[ObjectView]]:
    """Which camera looks for which object, and for which face.

    Args:
        objects: ``(scene name, texture key, role, size_m, upright_axis)`` per object;
            role ``item`` is the table item, ``shelf`` a shelf object.

    Returns:
        Camera name -> the views it should find.
    """
    views: dict[str, list[ObjectView]] = {TABLE_CAMERA: [], SHELF_CAMERA: []}
    for name, key, role, size_m, upright_axis in objects:
        if role == "item":
            views[TABLE_CAMERA].append(ObjectView(name, key, "item", size_m, upright_axis, "+z", "table"))
        else:
            views[SHELF_CAMERA].append(ObjectView(name, key, "shelf", size_m, upright_axis, "-x", "shelf"))
    return views


def rotation_error_deg(quaternion_a_wxyz: tuple[float, ...], quaternion_b_wxyz: tuple[float, ...]) -> float:
    """The angle of the rotation between two orientations, deg (0-180)."""
    dot = abs(float(np.dot(quaternion_a_wxyz, quaternion_b_wxyz)))
    dot /= float(np.linalg.norm(quaternion_a_wxyz) * np.linalg.norm(quaternion_b_wxyz))
    return math.degrees(2 * math.acos(min(1.0, dot)))


class ObjectsNotFoundError(RuntimeError):
    """Vision could not find every object; the message names them (the Perceive leaf fails)."""


class VisionPerceiver:
    """The executive's vision source: renders the cell cameras, returns the perceived scene.

    The objects' poses come from :class:`perception.pipeline.PosePipeline` (each object from
    the camera that looks for it); the fixtures and the shelf are the cell's calibration and
    the gripper the robot's own state, as on a real cell. Never invents a pose: if an
    object is not found, :meth:`__call__` raises :class:`ObjectsNotFoundError`.

    Args:
        sim: A ``SimCell`` built with ``render=True``.
        database: The object database (``executive perception build-db``).
    """

    def __init__(self, sim, database):
        self.sim = sim
        self.database = database
        self._pipeline = None  # built on the first call; keeps the references' keypoints

    def __call__(self):
        from dataclasses import replace

        from executive.backends.sim.rendered_camera import SimRenderedCamera
        from perception.pipeline import PosePipeline

        config = self.sim.cell.config
        if self._pipeline is None:
            self._pipeline = PosePipeline(self.database, cell_geometry(config))
        pipeline = self._pipeline
        truth = self.sim.state()
        specs = {placed.spec.name: placed.spec for placed in self.sim.scene_sample.objects}
        cameras = {c.name: c for c in config.cameras}
        estimates: dict[str, object] = {}
        # The item is looked for on the table first and, once stowed, among the shelf
        # objects (the side camera, its front face, the way the shelf objects are found).
        for pass_roles in ({}, {name: "shelf" for name, spec in specs.items() if spec.role == "item"}):
            todo = [
                (name, spec.texture_key, pass_roles.get(name, spec.role), spec.size_m, spec.upright_axis)
                for name, spec in specs.items()
                if name not in estimates
            ]
            if not todo:
                break
            for camera_name, views in object_views(todo).items():
                if not views or camera_name not in cameras:
                    continue
                camera = SimRenderedCamera(self.sim, camera_name)
                result = pipeline.perceive(
                    camera_name,
                    camera_model(cameras[camera_name]),
                    camera.capture(),
                    views,
                    contrast_threshold=contrast_threshold(camera_name),
                )
                for detection in result.detections:
                    if detection.found and detection.state is not None:
                        estimates[detection.name] = detection.state
        missing = [obj.name for obj in truth.objects if obj.name not in estimates]
        if missing:
            raise ObjectsNotFoundError(f"vision did not find {', '.join(missing)}")
        objects = tuple(
            replace(
                obj,
                position_in_world_m=tuple(float(v) for v in estimates[obj.name].position_in_world_m),
                quaternion_wxyz_in_world=tuple(
                    float(v) for v in estimates[obj.name].quaternion_wxyz_in_world
                ),
            )
            for obj in truth.objects
        )
        return replace(truth, objects=objects)
