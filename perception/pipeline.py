"""The pose pipeline: one camera frame and the objects expected in it, to object poses.

Per frame: SIFT keypoints once; per expected object: ratio-test matches against the
reference image of the face this camera sees, a RANSAC homography, the face's corners in
the image, then :mod:`perception.lifting` to a 6D pose. An object is *found* only with at
least ``min_inliers`` RANSAC inliers and a face that lifts to a plausible size; otherwise
the detection says why and carries no pose (the pipeline never invents one).

An object that is no cuboid (a lint roller, a jug) has a *relief* per face in the database:
how far behind the bounding face its surface lies. For it the matched reference keypoints
get 3D points, a RANSAC PnP replaces the homography, and the bounding face's corners,
projected with that pose, go through the same lifting and size check.

Which face a camera sees is the caller's choice (:class:`ObjectView`): the top camera the
table item's top face (+z), the side camera the shelf objects' front faces (-x).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Literal

import cv2
import numpy as np

from perception.camera_model import PinholeCamera
from perception.faces import (
    FaceName,
    face_corners_in_object_m,
    image_corners_px,
    reference_points_in_object_m,
)
from perception.features import (
    DEFAULT_CONTRAST_THRESHOLD,
    Features,
    HomographyFit,
    apply_homography,
    detect,
    fit_homography,
    fit_pose_ransac,
    ratio_matches,
)
from perception.lifting import LiftedPose, LiftError, lift_in_shelf, lift_on_table
from perception.object_database import ObjectDatabase
from skills.scene import ObjectRole, ObjectState, ShelfGeometry

MIN_INLIERS = 12  # fewer RANSAC inliers than this: not found


@dataclass(frozen=True)
class ObjectView:
    """An object the caller expects a camera to see.

    Attributes:
        name: Scene name (``shelf_0``, ``item``, ...).
        key: Database key of its texture.
        role: ``shelf`` or ``item``.
        size_m: Its cuboid size x, y, z in this scene (from the warehouse record), m.
        upright_axis: As in :class:`skills.scene.ObjectState`.
        face: The face the camera sees (``"+z"`` from above, ``"-x"`` from the shelf front).
        placement: ``table`` (lying on the table top) or ``shelf`` (in the shelf).
    """

    name: str
    key: str
    role: ObjectRole
    size_m: tuple[float, float, float]
    upright_axis: int
    face: FaceName
    placement: Literal["table", "shelf"]


@dataclass(frozen=True)
class CellGeometry:
    """What the cell fixes, for lifting.

    Attributes:
        table_top_height_m: Height of the table surface in the world, m.
        shelf: The shelf's pose and inner volume.
        front_face_margin_m: Shelf objects' front faces lie at least this far inside the
            opening and at most this far short of the back, m.
    """

    table_top_height_m: float
    shelf: ShelfGeometry
    front_face_margin_m: float = 0.0


@dataclass(frozen=True)
class Detection:
    """The outcome for one object in one frame.

    Attributes:
        name: The object's scene name.
        key: Its database key.
        face: The face looked for.
        camera: The camera's name.
        found: Whether a pose was estimated.
        inliers: RANSAC inliers (0 when no homography); the confidence.
        matches: Ratio-test matches before RANSAC.
        state: The estimated object, or None when not found.
        reason: Why it was not found ("" when found).
        corners_px: The face's corners in the image, shape (4, 2), or None.
        fit: The homography fit (for drawing), or None.
        angle_rad: The estimated yaw (table) or roll (shelf), or None.
    """

    name: str
    key: str
    face: FaceName
    camera: str
    found: bool
    inliers: int
    matches: int
    state: ObjectState | None
    reason: str
    corners_px: np.ndarray | None = field(default=None, compare=False)
    fit: HomographyFit | None = field(default=None, compare=False)
    angle_rad: float | None = None


@dataclass(frozen=True)
class FrameResult:
    """Every detection of one frame and how long the frame took.

    Attributes:
        camera: The camera's name.
        detections: One per expected object, in the order given.
        duration_ms: Wall time of keypoints, matching, homographies and lifting, ms.
        keypoints: SIFT keypoints found in the frame.
    """

    camera: str
    detections: tuple[Detection, ...]
    duration_ms: float
    keypoints: int


class PosePipeline:
    """SIFT + homography pose estimation against an object database.

    Args:
        database: Reference images of the objects' faces.
        geometry: The cell's table and shelf.
        min_inliers: RANSAC inliers an object needs to count as found.
    """

    def __init__(self, database: ObjectDatabase, geometry: CellGeometry, *, min_inliers: int = MIN_INLIERS):
        self.database = database
        self.geometry = geometry
        self.min_inliers = min_inliers
        self._reference_features: dict[tuple[str, str, float], Features] = {}

    def reference_features(
        self, key: str, face: FaceName, contrast_threshold: float = DEFAULT_CONTRAST_THRESHOLD
    ) -> tuple[Features, np.ndarray]:
        """SIFT features of a reference face (computed once per contrast threshold) and the
        image itself."""
        entry = self.database.entry(key)
        if face not in entry.faces:
            raise KeyError(f"database entry {key!r} has no {face} face")
        image = entry.faces[face]
        cache_key = (key, face, contrast_threshold)
        if cache_key not in self._reference_features:
            self._reference_features[cache_key] = detect(image, contrast_threshold)
        return self._reference_features[cache_key], image

    def perceive(
        self,
        camera_name: str,
        camera: PinholeCamera,
        image_rgb: np.ndarray,
        views: list[ObjectView],
        *,
        contrast_threshold: float = DEFAULT_CONTRAST_THRESHOLD,
    ) -> FrameResult:
        """Finds the expected objects in one frame.

        Args:
            camera_name: The camera's name (recorded in the detections).
            camera: Its calibration.
            image_rgb: The frame, RGB uint8 of shape (H, W, 3).
            views: The objects this camera should see.
            contrast_threshold: SIFT's contrast threshold for this frame and the reference
                faces it is matched against (both sides detected alike).

        Returns:
            One detection per view, in order.
        """
        started = time.perf_counter()
        expected = (camera.intrinsics.height_px, camera.intrinsics.width_px)
        if image_rgb.shape[:2] != expected:
            raise ValueError(
                f"{camera_name}: image is {image_rgb.shape[1]}x{image_rgb.shape[0]}, calibrated for {expected[1]}x{expected[0]}"
            )
        scene = detect(image_rgb, contrast_threshold)
        detections = tuple(
            self._detect_one(camera_name, camera, scene, view, contrast_threshold) for view in views
        )
        return FrameResult(camera_name, detections, (time.perf_counter() - started) * 1000.0, len(scene))

    def _detect_one(
        self,
        camera_name: str,
        camera: PinholeCamera,
        scene: Features,
        view: ObjectView,
        contrast_threshold: float,
    ) -> Detection:
        reference, image = self.reference_features(view.key, view.face, contrast_threshold)
        pairs = ratio_matches(reference, scene)

        def missing(
            reason: str, inliers: int = 0, fit: HomographyFit | None = None, corners=None
        ) -> Detection:
            return Detection(
                view.name,
                view.key,
                view.face,
                camera_name,
                False,
                inliers,
                len(pairs),
                None,
                reason,
                corners,
                fit,
            )

        if len(pairs) < self.min_inliers:
            return missing(f"{len(pairs)} matches, fewer than {self.min_inliers}")
        entry = self.database.entry(view.key)
        height_px, width_px = image.shape[:2]
        if view.face in entry.reliefs_m:
            fit, corners_px = self._fit_with_relief(camera, reference, scene, pairs, image, view)
        else:
            fit = fit_homography(reference.points_px[pairs[:, 0]], scene.points_px[pairs[:, 1]])
            corners_px = None
        if fit is None:
            return missing("no homography" if view.face not in entry.reliefs_m else "no pose")
        if fit.inlier_count < self.min_inliers:
            return missing(
                f"{fit.inlier_count} inliers, fewer than {self.min_inliers}", fit.inlier_count, fit
            )
        if corners_px is None:
            corners_px = apply_homography(fit.homography, image_corners_px(width_px, height_px))
        try:
            lifted = self._lift(corners_px, camera, view)
        except LiftError as error:
            return missing(str(error), fit.inlier_count, fit, corners_px)
        state = ObjectState(
            name=view.name,
            role=view.role,
            size_m=view.size_m,
            position_in_world_m=lifted.position_in_world_m,
            quaternion_wxyz_in_world=lifted.quaternion_wxyz_in_world,
            upright_axis=view.upright_axis,
        )
        return Detection(
            view.name,
            view.key,
            view.face,
            camera_name,
            True,
            fit.inlier_count,
            len(pairs),
            state,
            "",
            corners_px,
            fit,
            lifted.angle_rad,
        )

    def _fit_with_relief(
        self,
        camera: PinholeCamera,
        reference: Features,
        scene: Features,
        pairs: np.ndarray,
        image: np.ndarray,
        view: ObjectView,
    ) -> tuple[HomographyFit | None, np.ndarray | None]:
        """Face corners of an object that is no cuboid, from a PnP fit of its relief.

        The matched reference keypoints get their 3D points from the face's relief, a RANSAC
        PnP gives the object's pose, and the bounding face's corners are projected with it,
        so lifting (and its size check) treats them like a homography's corners. The fit is
        returned as the 4-corner homography (for drawing) with the PnP inliers.
        """
        entry = self.database.entry(view.key)
        height_px, width_px = image.shape[:2]
        reference_px = reference.points_px[pairs[:, 0]]
        image_px = scene.points_px[pairs[:, 1]]
        points_m = reference_points_in_object_m(
            view.face,
            entry.size_m,
            (width_px, height_px),
            reference_px,
            entry.reliefs_m[view.face],
            entry.reference_distance_m,
        )
        on_surface = np.all(np.isfinite(points_m), axis=1)
        pose = fit_pose_ransac(
            points_m[on_surface],
            image_px[on_surface],
            camera.intrinsics.matrix(),
            np.array(camera.distortion, float),
        )
        if pose is None:
            return None, None
        rotation, translation, inliers_on_surface = pose
        corners_in_camera = face_corners_in_object_m(view.face, entry.size_m) @ rotation.T + translation
        if not np.all(corners_in_camera[:, 2] > 0):
            return None, None
        corners_px = camera.project(
            corners_in_camera @ camera.rotation_camera_to_world.T + camera.position_in_world_m
        )
        inliers = np.zeros(len(pairs), bool)
        inliers[np.flatnonzero(on_surface)[inliers_on_surface]] = True
        homography = cv2.getPerspectiveTransform(
            image_corners_px(width_px, height_px).astype(np.float32), corners_px.astype(np.float32)
        )
        return HomographyFit(homography, reference_px, image_px, inliers), corners_px

    def _lift(self, corners_px: np.ndarray, camera: PinholeCamera, view: ObjectView) -> LiftedPose:
        if view.placement == "table":
            if view.face != "+z":
                raise LiftError(f"lifting on the table needs the +z face, not {view.face}")
            return lift_on_table(corners_px, camera, view.size_m, self.geometry.table_top_height_m)
        if view.face != "-x":
            raise LiftError(f"lifting in the shelf needs the -x face, not {view.face}")
        shelf = self.geometry.shelf
        margin = self.geometry.front_face_margin_m
        depth_range = (margin, max(margin, shelf.depth_m - view.size_m[0] - margin))
        return lift_in_shelf(corners_px, camera, view.size_m, shelf, depth_range)
