"""The simulator's rendered cameras, as :class:`perception.camera.Camera` implementations."""

from __future__ import annotations

import numpy as np

from executive.backends.sim.cell import SimCell
from executive.config.geometry import camera_model
from perception.camera_model import PinholeCamera


class SimRenderedCamera:
    """A cell camera rendered by MuJoCo (ideal pinhole, no noise, no distortion).

    Args:
        cell: A :class:`SimCell` built with ``render=True``.
        name: The camera's name in the cell file.
    """

    def __init__(self, cell: SimCell, name: str):
        config = next((c for c in cell.cell.config.cameras if c.name == name), None)
        if config is None:
            raise KeyError(f"no camera {name!r} in this cell")
        self.name = name
        self.model: PinholeCamera = camera_model(config)
        self._cell = cell

    def capture(self) -> np.ndarray:
        """The current frame, RGB uint8 of shape (height, width, 3), top row first."""
        return self._cell.render(self.name)
