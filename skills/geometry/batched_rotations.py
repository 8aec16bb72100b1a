"""Batched, differentiable rotations in torch (quaternions are (w, x, y, z)).

Key-pose generation composes fixed gripper orientations with parameter-dependent rotations;
these helpers keep that differentiable for gradient-based planners.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import torch


def quaternion_multiply(first: torch.Tensor, second: torch.Tensor) -> torch.Tensor:
    """Hamilton product ``first * second`` (apply ``second``, then ``first``).

    Args:
        first: Shape (..., 4).
        second: Shape (..., 4), broadcastable with ``first``.

    Returns:
        Shape (..., 4).
    """
    import torch

    w1, x1, y1, z1 = first.unbind(-1)
    w2, x2, y2, z2 = second.unbind(-1)
    return torch.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        dim=-1,
    )


def quaternion_about_axis(axis: str, angle_rad: torch.Tensor) -> torch.Tensor:
    """Quaternion of a rotation about a world axis.

    Args:
        axis: ``x``, ``y`` or ``z``.
        angle_rad: Shape (...,).

    Returns:
        Shape (..., 4).
    """
    import torch

    half = angle_rad / 2
    zero = torch.zeros_like(half)
    vector = [zero, zero, zero]
    vector["xyz".index(axis)] = torch.sin(half)
    return torch.stack([torch.cos(half), *vector], dim=-1)


def quaternion_from_matrix_constant(columns: list[list[float]], dtype=None) -> torch.Tensor:
    """Quaternion (4,) of a constant rotation given by its columns (the images of x, y, z);
    ``dtype`` defaults to float64."""
    import torch

    dtype = dtype or torch.float64
    import numpy as np
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(np.array(columns, dtype=float).T).as_quat()
    return torch.tensor([w, x, y, z], dtype=dtype)


def rotate_vector(quaternion: torch.Tensor, vector: torch.Tensor) -> torch.Tensor:
    """Rotates ``vector`` (..., 3) by unit ``quaternion`` (..., 4)."""
    import torch

    quaternion, vector = torch.broadcast_tensors(quaternion, torch.nn.functional.pad(vector, (1, 0)))
    vector = vector[..., 1:]
    w = quaternion[..., :1]
    u = quaternion[..., 1:]
    return vector + 2 * torch.cross(u, torch.cross(u, vector, dim=-1) + w * vector, dim=-1)
