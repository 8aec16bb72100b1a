"""``OpenCVCaptureCamera`` against a fake capture device (``cv2.VideoCapture``'s interface):
it asks for the calibrated resolution, converts BGR frames to RGB, refuses a device that
does not open, a failed read and a frame of the wrong size, and releases the device."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from perception.camera import Camera, CameraError, OpenCVCaptureCamera
from perception.camera_model import Intrinsics, PinholeCamera

WIDTH_PX, HEIGHT_PX = 8, 6


class FakeCapture:
    """A capture device that plays ``frames`` (BGR) in order, as ``cv2.VideoCapture`` reads."""

    def __init__(self, source, frames, *, opened: bool = True):
        self.source = source
        self.frames = list(frames)
        self.opened = opened
        self.settings: dict[int, float] = {}
        self.released = False

    def isOpened(self) -> bool:  # noqa: N802 - OpenCV's name
        return self.opened

    def set(self, property_id: int, value: float) -> bool:
        self.settings[property_id] = value
        return True

    def read(self):
        if not self.frames:
            return False, None
        return True, self.frames.pop(0)

    def release(self) -> None:
        self.released = True


def _model() -> PinholeCamera:
    return PinholeCamera(
        intrinsics=Intrinsics.from_fov(WIDTH_PX, HEIGHT_PX, 60.0),
        distortion=(0.0, 0.0, 0.0, 0.0, 0.0),
        rotation_camera_to_world=np.eye(3),
        position_in_world_m=np.zeros(3),
    )


def _bgr_frame(width_px: int = WIDTH_PX, height_px: int = HEIGHT_PX) -> np.ndarray:
    frame = np.zeros((height_px, width_px, 3), np.uint8)
    frame[..., 0] = 200  # blue
    frame[..., 2] = 10  # red
    frame[0, 0] = (1, 2, 3)
    return frame


def _camera(frames, **kwargs):
    devices: list[FakeCapture] = []

    def open_capture(source):
        devices.append(FakeCapture(source, frames, **kwargs))
        return devices[-1]

    camera = OpenCVCaptureCamera("side", _model(), source=2, open_capture=open_capture)
    return camera, devices[0]


def test_it_opens_the_source_at_the_calibrated_resolution():
    camera, device = _camera([])
    assert device.source == 2
    assert device.settings == {cv2.CAP_PROP_FRAME_WIDTH: WIDTH_PX, cv2.CAP_PROP_FRAME_HEIGHT: HEIGHT_PX}
    assert isinstance(camera, Camera) and camera.name == "side"


def test_a_frame_comes_back_rgb_top_row_first():
    camera, _ = _camera([_bgr_frame()])
    image = camera.capture()
    assert image.shape == (HEIGHT_PX, WIDTH_PX, 3) and image.dtype == np.uint8
    assert tuple(image[0, 0]) == (3, 2, 1)  # BGR (1, 2, 3) read as RGB
    assert tuple(image[1, 1]) == (10, 0, 200)


def test_a_source_that_does_not_open_is_a_camera_error():
    with pytest.raises(CameraError, match="cannot open video source 2"):
        _camera([], opened=False)


def test_a_failed_read_is_a_camera_error():
    camera, _ = _camera([])
    with pytest.raises(CameraError, match="'side': no frame"):
        camera.capture()


def test_a_frame_of_another_resolution_is_refused():
    camera, _ = _camera([_bgr_frame(width_px=WIDTH_PX * 2)])
    with pytest.raises(CameraError, match=r"frame is 16x6 px, calibrated for 8x6 px"):
        camera.capture()


def test_close_releases_the_device():
    camera, device = _camera([_bgr_frame()])
    camera.close()
    assert device.released


def test_without_a_factory_it_opens_cv2_videocapture():
    import inspect

    assert inspect.signature(OpenCVCaptureCamera).parameters["open_capture"].default is cv2.VideoCapture
