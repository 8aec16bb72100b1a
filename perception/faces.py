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
