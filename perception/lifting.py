"""From a face's corners in the image to the object's 6D pose, using what the cell fixes.

As in the paper, each camera estimates three degrees of freedom and the cell's geometry
gives the other three:

* top camera, item lying on the table: (x, y, yaw). The top face lies in the plane
  ``z = table top + thickness``; rays through its four image corners meet that plane, and
  the corners' centre and edge directions give x, y and yaw. z is half the thickness above
  the table; roll and pitch are zero.
* side camera, objects standing or leaning in the shelf: (y, z, roll) in the shelf frame.
  The front face (the object's -x face) lies in a plane ``x_shelf = depth`` facing the
  opening, with the object turned only about the shelf's x axis. The depth comes from a
  perspective-n-point fit of the face's known size, held within a prior range; the corners
  lifted onto that plane give y, z and roll; x is the face depth plus half the object's
  depth; yaw and pitch are the shelf's.

Angles: ``yaw`` is about world z; ``roll`` is right-handed about the shelf's x axis
(positive tips the object's top towards shelf -y).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from perception.camera_model import PinholeCamera
from perception.faces import face_corners_in_object_m, face_size_m
from skills.geometry.rotations import matrix_to_quaternion, rotation_about
from skills.scene import ShelfGeometry

MAX_SIZE_RATIO = 1.25  # a lifted face more than this much bigger or smaller than known is rejected


class LiftError(Exception):
    """The image corners do not lift to a plausible face (the message says why)."""


@dataclass(frozen=True)
class LiftedPose:
    """An object's pose from one face.

    Attributes:
        position_in_world_m: Object centre, shape (3,).
        quaternion_wxyz_in_world: Orientation, shape (4,).
        angle_rad: The estimated angle: yaw (table) or roll (shelf).
        face_corners_in_world_m: The lifted face corners, shape (4, 3).
    """

    position_in_world_m: tuple[float, float, float]
    quaternion_wxyz_in_world: tuple[float, float, float, float]
    angle_rad: float
    face_corners_in_world_m: np.ndarray


def _mean_angle(*angles_rad: float) -> float:
    return math.atan2(sum(math.sin(a) for a in angles_rad), sum(math.cos(a) for a in angles_rad))


def _edge_directions(corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean 'right' (TL->TR, BL->BR) and 'down' (TL->BL, TR->BR) edges of corners (4, k)."""
    right = ((corners[1] - corners[0]) + (corners[2] - corners[3])) / 2
    down = ((corners[3] - corners[0]) + (corners[2] - corners[1])) / 2
    return right, down


def _check_size(right: np.ndarray, down: np.ndarray, known_m: tuple[float, float]) -> None:
    for measured, known, axis in (
        (np.linalg.norm(right), known_m[0], "width"),
        (np.linalg.norm(down), known_m[1], "height"),
    ):
        ratio = measured / known
        if not (1 / MAX_SIZE_RATIO <= ratio <= MAX_SIZE_RATIO):
            raise LiftError(f"face {axis} lifts to {measured * 1000:.0f} mm, known {known * 1000:.0f} mm")


def check_quadrilateral(corners_px: np.ndarray) -> None:
    """Rejects image corners (4, 2) that are not a convex, consistently wound quadrilateral.

    Raises:
        LiftError: The homography folded, flipped or collapsed the face.
    """
    if not np.all(np.isfinite(corners_px)):
        raise LiftError("face corners map to infinity")
    crosses = []
    for index in range(4):
        a, b, c = corners_px[index], corners_px[(index + 1) % 4], corners_px[(index + 2) % 4]
        crosses.append(float(np.cross(b - a, c - b)))
    if not (all(v > 0 for v in crosses) or all(v < 0 for v in crosses)):
        raise LiftError("face corners do not form a convex quadrilateral")
    # Reference images have right x down into the page; seen from outside the winding in
    # the image must match (a negative winding means a mirrored face).
    if crosses[0] < 0:
        raise LiftError("face appears mirrored")


def lift_on_table(
    corners_px: np.ndarray,
    camera: PinholeCamera,
    object_size_m: tuple[float, float, float],
    table_top_height_m: float,
) -> LiftedPose:
    """Pose of an object lying on the table from its top (+z) face's image corners.

    Args:
        corners_px: Top-face corners in the image, shape (4, 2), in the order of
            :func:`perception.faces.face_corners_in_object_m`.
        camera: The calibrated camera.
        object_size_m: Cuboid size x, y, z.
        table_top_height_m: Height of the table surface in the world.

    Raises:
        LiftError: The corners are not a plausible top face.
    """
    check_quadrilateral(corners_px)
    top_z = table_top_height_m + object_size_m[2]
    corners = camera.intersect_plane(corners_px, np.array([0.0, 0.0, top_z]), np.array([0.0, 0.0, 1.0]))
    if not np.all(np.isfinite(corners)):
        raise LiftError("face corner rays miss the table plane")
    right, down = _edge_directions(corners[:, :2])
    _check_size(right, down, face_size_m("+z", object_size_m))
    # right = object +x = (cos yaw, sin yaw); down = object -y = (sin yaw, -cos yaw).
    yaw = _mean_angle(math.atan2(right[1], right[0]), math.atan2(down[0], -down[1]))
    centre = corners.mean(axis=0)
    position = (float(centre[0]), float(centre[1]), table_top_height_m + object_size_m[2] / 2)
    quaternion = matrix_to_quaternion(rotation_about("z", yaw))
    return LiftedPose(position, tuple(float(v) for v in quaternion), yaw, corners)


def face_depth_by_size(
    corners_px: np.ndarray, camera: PinholeCamera, object_size_m: tuple[float, float, float], face: str
) -> np.ndarray:
    """The face centre (3,) in the world from a perspective-n-point fit of its known size."""
    object_points = face_corners_in_object_m(face, object_size_m)
    object_points = object_points - object_points.mean(axis=0)
    ok, rvec, tvec = cv2.solvePnP(
        object_points.astype(np.float64),
        corners_px.astype(np.float64),
        camera.intrinsics.matrix(),
        np.array(camera.distortion, float),
        flags=cv2.SOLVEPNP_IPPE,
    )
    if not ok:
        raise LiftError("no perspective-n-point solution for the face")
    return camera.rotation_camera_to_world @ tvec.ravel() + camera.position_in_world_m


def lift_in_shelf(
    corners_px: np.ndarray,
    camera: PinholeCamera,
    object_size_m: tuple[float, float, float],
    shelf: ShelfGeometry,
    face_depth_range_in_shelf_m: tuple[float, float],
) -> LiftedPose:
    """Pose of an object standing or leaning in the shelf from its front (-x) face.

    Args:
        corners_px: Front-face corners in the image, shape (4, 2), in the order of
            :func:`perception.faces.face_corners_in_object_m`.
        camera: The calibrated camera.
        object_size_m: Cuboid size x (depth), y (thickness), z (height).
        shelf: The shelf's pose and inner volume.
        face_depth_range_in_shelf_m: Where the front face may lie along the shelf's x axis
            (min, max), m: the size-based depth estimate is clipped to it.

    Raises:
        LiftError: The corners are not a plausible front face.
    """
    check_quadrilateral(corners_px)
    centre_by_size = shelf.to_shelf_frame(face_depth_by_size(corners_px, camera, object_size_m, "-x"))
    face_depth = float(np.clip(centre_by_size[0], *face_depth_range_in_shelf_m))
    yaw = rotation_about("z", shelf.yaw_rad)
    plane_point = shelf.to_world_frame(np.array([face_depth, 0.0, 0.0]))
    corners = camera.intersect_plane(corners_px, plane_point, yaw[:, 0])
    if not np.all(np.isfinite(corners)):
        raise LiftError("face corner rays miss the face plane")
    in_shelf = shelf.to_shelf_frame(corners)[:, 1:]  # (y, z)
    right, down = _edge_directions(in_shelf)
    _check_size(right, down, face_size_m("-x", object_size_m))
    # right = object -y = (-cos roll, -sin roll); down = object -z = (sin roll, -cos roll).
    roll = _mean_angle(math.atan2(-right[1], -right[0]), math.atan2(down[0], -down[1]))
    centre_y, centre_z = in_shelf.mean(axis=0)
    centre = shelf.to_world_frame(np.array([face_depth + object_size_m[0] / 2, centre_y, centre_z]))
    quaternion = matrix_to_quaternion(yaw @ rotation_about("x", roll))
    return LiftedPose(tuple(float(v) for v in centre), tuple(float(v) for v in quaternion), roll, corners)
