"""Where images come from: the :class:`Camera` protocol and the real OpenCV-capture camera.

The simulator's rendered camera implements the same protocol in
``executive.backends.sim.rendered_camera`` (perception never imports a backend).

:class:`OpenCVCaptureCamera` is the hardware boundary, a real cell's camera source: it is
written against OpenCV's ``VideoCapture`` API and tested against a fake capture device
(``tests/unit/test_opencv_capture_camera.py``); no physical camera is attached to the
development machines. The paper's OAK-D Pro shows up as a UVC device, so
``VideoCapture(index)`` reads its RGB stream without the optional DepthAI SDK.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import cv2
import numpy as np

from perception.camera_model import PinholeCamera


class CameraError(Exception):
    """A camera could not be opened or gave no usable frame."""


@runtime_checkable
class Camera(Protocol):
    """A calibrated camera that gives RGB frames.

    Attributes:
        name: The camera's name in the cell file.
        model: Its calibration (intrinsics, distortion, extrinsics).
    """

    name: str
    model: PinholeCamera

    def capture(self) -> np.ndarray:
        """One frame, RGB uint8 of shape (height, width, 3), top row first.

        Raises:
            CameraError: No frame could be read.
        """
        ...


class OpenCVCaptureCamera:
    """A real camera read through ``cv2.VideoCapture``.

    Args:
        name: The camera's name in the cell file.
        model: Its calibration; frames must have the calibrated resolution.
        source: Device index (``0``) or a stream URL / device path.
        open_capture: Opens ``source``; returns an object with ``VideoCapture``'s
            ``isOpened()``, ``set(property, value)``, ``read() -> (ok, frame_bgr)`` and
            ``release()`` (default ``cv2.VideoCapture``; a test passes a fake device).

    Raises:
        CameraError: The source cannot be opened.
    """

    def __init__(
        self,
        name: str,
        model: PinholeCamera,
        source: int | str = 0,
        *,
        open_capture: Callable[[int | str], Any] = cv2.VideoCapture,
    ):
        self.name = name
        self.model = model
        self._capture = open_capture(source)
        if not self._capture.isOpened():
            raise CameraError(f"camera {name!r}: cannot open video source {source!r}")
        self._capture.set(cv2.CAP_PROP_FRAME_WIDTH, model.intrinsics.width_px)
        self._capture.set(cv2.CAP_PROP_FRAME_HEIGHT, model.intrinsics.height_px)

    def capture(self) -> np.ndarray:
        """One RGB frame at the calibrated resolution (see :meth:`Camera.capture`)."""
        ok, frame_bgr = self._capture.read()
        if not ok or frame_bgr is None:
            raise CameraError(f"camera {self.name!r}: no frame")
        expected = (self.model.intrinsics.height_px, self.model.intrinsics.width_px)
        if frame_bgr.shape[:2] != expected:
            raise CameraError(
                f"camera {self.name!r}: frame is {frame_bgr.shape[1]}x{frame_bgr.shape[0]} px, "
                f"calibrated for {expected[1]}x{expected[0]} px"
            )
        return cv2.cvtColor(frame_bgr, cv2.COLOR_BGR2RGB)

    def close(self) -> None:
        """Releases the device."""
        self._capture.release()
