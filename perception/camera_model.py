"""The pinhole camera model: intrinsics, lens distortion, extrinsics, projection, rays.

Conventions (OpenCV's): the camera frame has x right, y down, z forward (the optical axis);
pixel coordinates ``(u, v)`` have the centre of the top-left pixel at ``(0, 0)``. Extrinsics
are ``rotation_camera_to_world`` (3, 3), whose columns are the camera's axes in the world,
and ``position_in_world_m`` (3,), the optical centre.

A renderer's vertical field of view gives ``fy = (height / 2) / tan(fov_y / 2)`` with square
pixels and the principal point at the image centre, ``((width - 1) / 2, (height - 1) / 2)``
in the pixel-centre convention above.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics in pixels.

    Attributes:
        fx_px: Focal length along u, px.
        fy_px: Focal length along v, px.
        cx_px: Principal point u, px.
        cy_px: Principal point v, px.
        width_px: Image width, px.
        height_px: Image height, px.
    """

    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float
    width_px: int
    height_px: int

    @classmethod
    def from_fov(cls, width_px: int, height_px: int, fov_y_deg: float) -> Intrinsics:
        """Intrinsics of an ideal renderer camera with square pixels."""
        focal_px = (height_px / 2.0) / math.tan(math.radians(fov_y_deg) / 2.0)
        return cls(focal_px, focal_px, (width_px - 1) / 2.0, (height_px - 1) / 2.0, width_px, height_px)

    def matrix(self) -> np.ndarray:
        """The 3 x 3 camera matrix K."""
        return np.array([[self.fx_px, 0.0, self.cx_px], [0.0, self.fy_px, self.cy_px], [0.0, 0.0, 1.0]])


def look_at_rotation(position_in_world_m: np.ndarray, look_at_in_world_m: np.ndarray) -> np.ndarray:
    """``rotation_camera_to_world`` (3, 3) of a camera at ``position`` looking at ``look_at``.

    Image up is world +z projected, or world +x when looking (nearly) straight down; the same
    rule the simulator uses to place its cameras, so a cell's camera section means the same
    camera in both.
    """
    forward = np.asarray(look_at_in_world_m, float) - np.asarray(position_in_world_m, float)
    forward /= np.linalg.norm(forward)
    reference_up = np.array([0.0, 0.0, 1.0]) if abs(forward[2]) < 0.99 else np.array([1.0, 0.0, 0.0])
    right = np.cross(forward, reference_up)
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    return np.stack([right, -up, forward], axis=1)


@dataclass(frozen=True)
class PinholeCamera:
    """A calibrated camera.

    Attributes:
        intrinsics: Focal lengths, principal point, resolution.
        distortion: OpenCV coefficients ``(k1, k2, p1, p2, k3)``, shape (5,); zeros for none.
        rotation_camera_to_world: Shape (3, 3).
        position_in_world_m: Shape (3,).
    """

    intrinsics: Intrinsics
    distortion: tuple[float, float, float, float, float]
    rotation_camera_to_world: np.ndarray
    position_in_world_m: np.ndarray

    @classmethod
    def from_look_at(
        cls,
        position_in_world_m: tuple[float, float, float],
        look_at_in_world_m: tuple[float, float, float],
        intrinsics: Intrinsics,
        distortion: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0),
    ) -> PinholeCamera:
        """A camera placed by position and look-at point (as in a cell file)."""
        position = np.asarray(position_in_world_m, float)
        rotation = look_at_rotation(position, np.asarray(look_at_in_world_m, float))
        return cls(intrinsics, tuple(float(v) for v in distortion), rotation, position)

    def project(self, points_in_world_m: np.ndarray) -> np.ndarray:
        """Pixel coordinates of world points.

        Args:
            points_in_world_m: Shape (N, 3), in front of the camera.

        Returns:
            Shape (N, 2), ``(u, v)`` in px (distortion applied).
        """
        points = np.asarray(points_in_world_m, float).reshape(-1, 3)
        rotation_world_to_camera = self.rotation_camera_to_world.T
        rvec, _ = cv2.Rodrigues(rotation_world_to_camera)
        tvec = -rotation_world_to_camera @ self.position_in_world_m
        pixels, _ = cv2.projectPoints(
            points, rvec, tvec, self.intrinsics.matrix(), np.array(self.distortion, float)
        )
        return pixels.reshape(-1, 2)

    def rays_in_world(self, pixels: np.ndarray) -> np.ndarray:
        """Unit viewing directions through pixels (distortion removed).

        Args:
            pixels: Shape (N, 2), ``(u, v)`` in px.

        Returns:
            Shape (N, 3), unit vectors in the world frame from the optical centre.
        """
        pixels = np.asarray(pixels, float).reshape(-1, 1, 2)
        normalised = cv2.undistortPoints(
            pixels, self.intrinsics.matrix(), np.array(self.distortion, float)
        ).reshape(-1, 2)
        directions = np.concatenate([normalised, np.ones((len(normalised), 1))], axis=1)
        directions = directions @ self.rotation_camera_to_world.T
        return directions / np.linalg.norm(directions, axis=1, keepdims=True)

    def intersect_plane(
        self, pixels: np.ndarray, plane_point_in_world_m: np.ndarray, plane_normal_in_world: np.ndarray
    ) -> np.ndarray:
        """Where the rays through ``pixels`` meet a plane.

        Args:
            pixels: Shape (N, 2), px.
            plane_point_in_world_m: A point of the plane, shape (3,).
            plane_normal_in_world: The plane's normal, shape (3,).

        Returns:
            Shape (N, 3), world points; NaN rows where a ray is parallel to the plane or
            meets it behind the camera.
        """
        directions = self.rays_in_world(pixels)
        normal = np.asarray(plane_normal_in_world, float)
        offset = float(normal @ (np.asarray(plane_point_in_world_m, float) - self.position_in_world_m))
        along = directions @ normal
        with np.errstate(divide="ignore", invalid="ignore"):
            distance = offset / along
        points = self.position_in_world_m + distance[:, None] * directions
        points[~(np.abs(along) > 1e-9) | ~(distance > 0)] = np.nan
        return points
