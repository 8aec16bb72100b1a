"""The six faces of a cuboid and how a reference image of a face is laid out.

A reference image shows one face as seen from outside, looking against its normal: image
right is the face's ``right`` axis and image down its ``down`` axis (both in the object
frame), so that ``right x down = -normal`` (OpenCV's camera frame looking at the face). The
image spans the face exactly: pixel ``(u, v)`` of a ``W x H`` image is the face point at
``(u + 0.5) / W`` along right and ``(v + 0.5) / H`` along down from the top-left corner.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FaceName = str  # one of FACES' keys: "+x", "-x", "+y", "-y", "+z", "-z"


@dataclass(frozen=True)
class FaceAxes:
    """A face's outward normal and its image axes, unit vectors in the object frame."""

    normal: tuple[float, float, float]
    right: tuple[float, float, float]
    down: tuple[float, float, float]


FACES: dict[FaceName, FaceAxes] = {
    "+x": FaceAxes(normal=(1, 0, 0), right=(0, 1, 0), down=(0, 0, -1)),
    "-x": FaceAxes(normal=(-1, 0, 0), right=(0, -1, 0), down=(0, 0, -1)),
    "+y": FaceAxes(normal=(0, 1, 0), right=(-1, 0, 0), down=(0, 0, -1)),
    "-y": FaceAxes(normal=(0, -1, 0), right=(1, 0, 0), down=(0, 0, -1)),
    "+z": FaceAxes(normal=(0, 0, 1), right=(1, 0, 0), down=(0, -1, 0)),
    "-z": FaceAxes(normal=(0, 0, -1), right=(1, 0, 0), down=(0, 1, 0)),
}


def face_size_m(face: FaceName, size_m: tuple[float, float, float]) -> tuple[float, float]:
    """The face's extent ``(width along right, height along down)`` for a cuboid of ``size_m``."""
    axes = FACES[face]
    size = np.asarray(size_m, float)
    return float(np.abs(np.array(axes.right)) @ size), float(np.abs(np.array(axes.down)) @ size)


def face_corners_in_object_m(face: FaceName, size_m: tuple[float, float, float]) -> np.ndarray:
    """The face's corners in the object frame, shape (4, 3): top-left, top-right,
    bottom-right, bottom-left as the reference image shows them."""
    axes = FACES[face]
    size = np.asarray(size_m, float)
    normal, right, down = (np.array(v, float) for v in (axes.normal, axes.right, axes.down))
    centre = normal * (np.abs(normal) @ size) / 2
    width, height = face_size_m(face, size_m)
    return np.array(
        [
            centre + sign_u * width / 2 * right + sign_v * height / 2 * down
            for sign_u, sign_v in ((-1, -1), (1, -1), (1, 1), (-1, 1))
        ]
    )


def image_corners_px(width_px: int, height_px: int) -> np.ndarray:
    """The face corners in a reference image's pixel coordinates, shape (4, 2), same order
    as :func:`face_corners_in_object_m` (pixel centres at integers, so edges at -0.5)."""
    return np.array(
        [[-0.5, -0.5], [width_px - 0.5, -0.5], [width_px - 0.5, height_px - 0.5], [-0.5, height_px - 0.5]]
    )


def reference_points_in_object_m(
    face: FaceName,
    size_m: tuple[float, float, float],
    image_size_px: tuple[int, int],
    points_px: np.ndarray,
    relief_m: np.ndarray,
    reference_distance_m: float,
) -> np.ndarray:
    """3D object-frame points (N, 3) of reference pixels (N, 2) of a face with a relief.

    The reference camera sat ``reference_distance_m`` out along the face's normal from its
    centre, looking at it; the surface point seen at a pixel lies on the ray through the
    pixel's face-plane point, ``relief`` further from the camera than the plane. NaN rows
    where the relief has no surface.

    Args:
        face: The face.
        size_m: The cuboid the face bounds.
        image_size_px: The reference image's ``(width, height)``.
        points_px: Reference pixels ``(u, v)``.
        relief_m: The face's relief (H, W), m behind the face plane (NaN: no surface).
        reference_distance_m: The reference camera's distance from the face plane, m.
    """
    width_px, height_px = image_size_px
    points = np.asarray(points_px, float).reshape(-1, 2)
    top_left = face_corners_in_object_m(face, size_m)[0]
    axes = FACES[face]
    normal, right, down = (np.array(v, float) for v in (axes.normal, axes.right, axes.down))
    width_m, height_m = face_size_m(face, size_m)
    on_plane = (
        top_left
        + np.outer((points[:, 0] + 0.5) / width_px * width_m, right)
        + np.outer((points[:, 1] + 0.5) / height_px * height_m, down)
    )
    columns = np.clip(np.round(points[:, 0]).astype(int), 0, width_px - 1)
    rows = np.clip(np.round(points[:, 1]).astype(int), 0, height_px - 1)
    relief = relief_m[rows, columns].astype(float)
    centre = normal * (np.abs(normal) @ np.asarray(size_m, float)) / 2
    camera = centre + normal * reference_distance_m
    return camera + (on_plane - camera) * ((reference_distance_m + relief) / reference_distance_m)[:, None]
