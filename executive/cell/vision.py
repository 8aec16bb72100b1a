"""Vision as a cell's scene source: cameras and the object manifest in, the perceived scene out.

The executive's Perceive step (and ``executive perceive``) use these to turn a cell's
cameras and manifest into the inputs :class:`perception.pipeline.PosePipeline` needs. The top
camera looks for the table item's top face; the side camera for each shelf object's front
face. Object sizes come from the scene's object list (what a warehouse system reports);
poses come from the images only.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import replace

import numpy as np

from executive.backends.session import ManifestEntry
from executive.config.geometry import cell_geometry
from executive.config.schema import CellConfig
from perception.camera import Camera
from perception.features import DEFAULT_CONTRAST_THRESHOLD
from perception.object_database import ObjectDatabase
from perception.pipeline import ObjectView, PosePipeline
from skills.scene import SceneState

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
    """The executive's vision source: reads the cell cameras, returns the perceived scene.

    The objects' poses come from :class:`perception.pipeline.PosePipeline` (each object from
    the camera that looks for it); the fixtures, the shelf and the gripper come from
    ``scene_template`` (the cell's calibration and the robot's own state: in simulation the
    simulator's scene, whose object poses are all replaced). Never invents a pose: if an
    object is not found, :meth:`__call__` raises :class:`ObjectsNotFoundError`.

    Args:
        config: The cell's config (cameras, table and shelf geometry).
        cameras: The cell's cameras by name (:class:`perception.camera.Camera`).
        database: The object database (``executive perception build-db``).
        manifest: Returns the objects the cell expects now (they change with the scene).
        scene_template: Returns the scene whose object poses vision replaces.
    """

    def __init__(
        self,
        config: CellConfig,
        cameras: Mapping[str, Camera],
        database: ObjectDatabase,
        manifest: Callable[[], tuple[ManifestEntry, ...]],
        scene_template: Callable[[], SceneState],
    ):
        self.config = config
        self.cameras = cameras
        self.database = database
        self.manifest = manifest
        self.scene_template = scene_template
        self._pipeline: PosePipeline | None = None  # built on the first call; keeps the references' keypoints

    def __call__(self) -> SceneState:
        if self._pipeline is None:
            self._pipeline = PosePipeline(self.database, cell_geometry(self.config))
        pipeline = self._pipeline
        template = self.scene_template()
        entries = {entry.name: entry for entry in self.manifest()}
        estimates: dict[str, object] = {}
        # The item is looked for on the table first and, once stowed, among the shelf
        # objects (the side camera, its front face, the way the shelf objects are found).
        for pass_roles in ({}, {name: "shelf" for name, entry in entries.items() if entry.role == "item"}):
            todo = [
                (name, entry.texture_key, pass_roles.get(name, entry.role), entry.size_m, entry.upright_axis)
                for name, entry in entries.items()
                if name not in estimates
            ]
            if not todo:
                break
            for camera_name, views in object_views(todo).items():
                if not views or camera_name not in self.cameras:
                    continue
                camera = self.cameras[camera_name]
                result = pipeline.perceive(
                    camera_name,
                    camera.model,
                    camera.capture(),
                    views,
                    contrast_threshold=contrast_threshold(camera_name),
                )
                for detection in result.detections:
                    if detection.found and detection.state is not None:
                        estimates[detection.name] = detection.state
        missing = [obj.name for obj in template.objects if obj.name not in estimates]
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
            for obj in template.objects
        )
        return replace(template, objects=objects)
