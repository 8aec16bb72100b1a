"""An MP4 of one camera while the tree runs (cv2.VideoWriter, mp4v codec)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

VIDEO_FPS = 5.0  # frames per second of robot time (the file plays in real time; each
# 640x480 render costs ~75 ms on a 2-core CPU, so 5 fps adds ~0.4 s per robot second)


class VideoError(Exception):
    """The video file cannot be written."""


class CameraVideo:
    """Writes RGB frames of a fixed size to an MP4 file.

    Args:
        path: The ``.mp4`` file.
        width_px: Frame width.
        height_px: Frame height.
        fps: Frames per second.
    """

    def __init__(self, path: str | Path, width_px: int, height_px: int, fps: float = VIDEO_FPS):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.size = (width_px, height_px)
        self.fps = fps
        self.frames = 0
        self._writer = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*"mp4v"), fps, self.size)
        if not self._writer.isOpened():
            raise VideoError(f"{self.path}: OpenCV cannot write an mp4v video here")

    def add(self, frame_rgb: np.ndarray) -> None:
        """Appends one (H, W, 3) uint8 RGB frame."""
        if (frame_rgb.shape[1], frame_rgb.shape[0]) != self.size:
            raise ValueError(
                f"frame is {frame_rgb.shape[1]}x{frame_rgb.shape[0]}, video is {self.size[0]}x{self.size[1]}"
            )
        self._writer.write(cv2.cvtColor(frame_rgb, cv2.COLOR_RGB2BGR))
        self.frames += 1

    def close(self) -> None:
        """Finishes the file."""
        self._writer.release()
