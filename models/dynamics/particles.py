"""Particles: points sampled uniformly inside an object's solid, in the object's frame.

The dynamics models represent every object as particles; the simulator reports them in
the world frame by applying each object's pose to these object-frame samples.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np


@dataclass(frozen=True)
class SolidPart:
    """A primitive solid in the object's frame.

    Attributes:
        shape: ``box`` or ``cylinder``.
        center_m: Centre in the object frame, shape (3,).
        size_m: Box full extent along x, y, z (boxes only).
        radius_m: Cylinder radius (cylinders only).
        length_m: Cylinder length along ``axis`` (cylinders only).
        axis: Cylinder axis in the object frame (cylinders only).
    """

    shape: Literal["box", "cylinder"]
    center_m: tuple[float, float, float]
    size_m: tuple[float, float, float] | None = None
    radius_m: float | None = None
    length_m: float | None = None
    axis: Literal["x", "y", "z"] | None = None

    def extent_m(self) -> np.ndarray:
        """Full bounding-box extent of the part along x, y, z, shape (3,)."""
        if self.shape == "box":
            return np.array(self.size_m, dtype=float)
        extent = np.full(3, 2.0 * float(self.radius_m))
        extent["xyz".index(self.axis)] = float(self.length_m)
        return extent

    def volume_m3(self) -> float:
        """Volume of the part (m^3)."""
        if self.shape == "box":
            return float(np.prod(self.size_m))
        return float(np.pi * float(self.radius_m) ** 2 * float(self.length_m))

    def contains(self, points_m: np.ndarray) -> np.ndarray:
        """Boolean mask, shape (N,), of which points (N, 3) lie inside the part."""
        local = np.asarray(points_m) - np.array(self.center_m)
        if self.shape == "box":
            return np.all(np.abs(local) <= np.array(self.size_m) / 2, axis=1)
        axis_index = "xyz".index(self.axis)
        radial = np.delete(local, axis_index, axis=1)
        return (np.abs(local[:, axis_index]) <= float(self.length_m) / 2) & (
            np.sum(radial**2, axis=1) <= float(self.radius_m) ** 2
        )


def sample_particles(parts: tuple[SolidPart, ...], count: int, rng: np.random.Generator) -> np.ndarray:
    """Samples ``count`` points uniformly inside the union of ``parts``.

    Rejection sampling from the parts' joint bounding box, so the density is uniform over
    the solid's volume whatever its shape.

    Args:
        parts: The solid, in its object frame.
        count: Number of particles, at least 1.
        rng: Source of randomness (explicit, so particles are reproducible).

    Returns:
        Shape (count, 3), metres in the object frame.
    """
    if count < 1:
        raise ValueError(f"particle count must be at least 1 (got {count})")
    low = np.min([np.array(p.center_m) - p.extent_m() / 2 for p in parts], axis=0)
    high = np.max([np.array(p.center_m) + p.extent_m() / 2 for p in parts], axis=0)
    accepted: list[np.ndarray] = []
    total = 0
    while total < count:
        candidates = rng.uniform(low, high, size=(max(64, 2 * count), 3))
        inside = np.zeros(len(candidates), dtype=bool)
        for part in parts:
            inside |= part.contains(candidates)
        accepted.append(candidates[inside])
        total += int(inside.sum())
    return np.concatenate(accepted)[:count]
