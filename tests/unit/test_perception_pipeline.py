"""The pose pipeline end to end on synthetic images, the not-found path, the database."""

import json
import math

import cv2
import numpy as np
import pytest

from perception.camera_model import Intrinsics, PinholeCamera
from perception.faces import face_corners_in_object_m, image_corners_px
from perception.object_database import DatabaseError, ObjectDatabase, ObjectEntry
from perception.pipeline import CellGeometry, ObjectView, PosePipeline
from skills.geometry.rotations import rotation_about
from skills.scene import ShelfGeometry

CAMERA = PinholeCamera.from_look_at(
    (-0.28, 0.05, 1.50), (-0.28, 0.05, 0.80), Intrinsics.from_fov(640, 480, 45.0)
)
GEOMETRY = CellGeometry(
    table_top_height_m=0.80, shelf=ShelfGeometry((0.0, -0.05, 0.81), 0.0, 0.35, 0.25, 0.40)
)
SIZE = (0.19, 0.24, 0.045)
VIEW = ObjectView("item", "book", "item", SIZE, 1, "+z", "table")


def _pattern(seed: int, width: int, height: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    image = np.full((height, width, 3), 128, np.uint8)
    for _ in range(300):
        centre = (int(rng.integers(0, width)), int(rng.integers(0, height)))
        colour = tuple(int(v) for v in rng.integers(0, 256, 3))
        if rng.uniform() < 0.5:
            cv2.circle(image, centre, int(rng.integers(3, 15)), colour, -1)
        else:
            cv2.rectangle(
                image,
                centre,
                (centre[0] + int(rng.integers(4, 25)), centre[1] + int(rng.integers(4, 25))),
                colour,
                -1,
            )
    return image


REFERENCE = _pattern(1, 380, 480)  # the +z face at 2 px/mm
DATABASE = ObjectDatabase({"book": ObjectEntry("book", SIZE, {"+z": REFERENCE}, 2000.0)})


def _scene_with_item(position, yaw_deg) -> np.ndarray:
    """A camera image with the reference face warped to where the item would appear."""
    corners_world = (
        np.asarray(position)
        + face_corners_in_object_m("+z", SIZE) @ rotation_about("z", math.radians(yaw_deg)).T
    )
    corners_px = CAMERA.project(corners_world)
    warp = cv2.getPerspectiveTransform(
        image_corners_px(380, 480).astype(np.float32), corners_px.astype(np.float32)
    )
    background = _pattern(99, 640, 480) // 3 + 60
    warped = cv2.warpPerspective(REFERENCE, warp, (640, 480), flags=cv2.INTER_AREA)
    mask = cv2.warpPerspective(np.full((480, 380), 255, np.uint8), warp, (640, 480)) > 128
    background[mask] = warped[mask]
    return background


def test_finds_the_item_and_recovers_its_pose():
    position = (-0.26, 0.02, 0.80 + SIZE[2] / 2)
    image = _scene_with_item(position, yaw_deg=4.0)
    result = PosePipeline(DATABASE, GEOMETRY).perceive("top", CAMERA, image, [VIEW])
    (detection,) = result.detections
    assert detection.found and detection.reason == ""
    assert detection.inliers >= 30
    error_mm = 1000 * np.linalg.norm(np.subtract(detection.state.position_in_world_m, position))
    assert error_mm < 2.0
    assert math.degrees(detection.angle_rad) == pytest.approx(4.0, abs=0.5)
    assert result.duration_ms > 0 and result.keypoints > 0


def test_an_absent_object_is_not_found_and_gets_no_pose():
    image = _pattern(99, 640, 480) // 3 + 60  # the item is not in the picture
    (detection,) = PosePipeline(DATABASE, GEOMETRY).perceive("top", CAMERA, image, [VIEW]).detections
    assert not detection.found
    assert detection.state is None and detection.angle_rad is None
    assert "fewer than" in detection.reason


def test_a_known_size_that_does_not_match_is_not_found():
    image = _scene_with_item((-0.26, 0.02, 0.80 + SIZE[2] / 2), yaw_deg=0.0)
    wrong = ObjectView("item", "book", "item", (0.12, 0.24, 0.045), 1, "+z", "table")
    (detection,) = PosePipeline(DATABASE, GEOMETRY).perceive("top", CAMERA, image, [wrong]).detections
    assert not detection.found and detection.state is None
    assert "lifts to" in detection.reason


def test_a_frame_of_the_wrong_resolution_is_refused():
    with pytest.raises(ValueError, match="calibrated for 640x480"):
        PosePipeline(DATABASE, GEOMETRY).perceive("top", CAMERA, np.zeros((240, 320, 3), np.uint8), [VIEW])


def test_unknown_object_names_the_build_command():
    other = ObjectView("item", "chex_box", "item", SIZE, 1, "+z", "table")
    with pytest.raises(DatabaseError, match="build-db"):
        PosePipeline(DATABASE, GEOMETRY).perceive("top", CAMERA, np.zeros((480, 640, 3), np.uint8), [other])


def test_database_round_trip(tmp_path):
    DATABASE.save(tmp_path)
    loaded = ObjectDatabase.load(tmp_path)
    assert np.array_equal(loaded.entry("book").faces["+z"], REFERENCE)
    assert loaded.entry("book").size_m == SIZE


def test_malformed_database_index_is_one_line(tmp_path):
    DATABASE.save(tmp_path)
    index = json.loads((tmp_path / "index.json").read_text())
    index["entries"][0]["size_m"] = [0.19, -1.0, 0.045]
    (tmp_path / "index.json").write_text(json.dumps(index))
    with pytest.raises(DatabaseError) as raised:
        ObjectDatabase.load(tmp_path)
    assert "entries.0.size_m.1" in str(raised.value) and "\n" not in str(raised.value)


def test_missing_database_says_how_to_make_one(tmp_path):
    with pytest.raises(DatabaseError, match="build-db"):
        ObjectDatabase.load(tmp_path / "nowhere")


def test_a_lower_contrast_threshold_keeps_more_of_a_dim_faces_keypoints():
    # The shelf camera sees faces at about half their references' brightness and contrast;
    # here the whole frame is dimmed to a third, with a mean near the shelf's 50 grey levels.
    position = (-0.26, 0.02, 0.80 + SIZE[2] / 2)
    dim = (_scene_with_item(position, yaw_deg=4.0).astype(float) / 3 + 10).astype(np.uint8)
    pipeline = PosePipeline(DATABASE, GEOMETRY)
    default = pipeline.perceive("top", CAMERA, dim, [VIEW]).detections[0]
    lower = pipeline.perceive("top", CAMERA, dim, [VIEW], contrast_threshold=0.015).detections[0]
    assert lower.found and lower.inliers >= 2 * max(default.inliers, 1), (default.inliers, lower.inliers)
    error_mm = 1000 * np.linalg.norm(np.subtract(lower.state.position_in_world_m, position))
    assert error_mm < 2.0
    # References are detected with each frame's threshold (cached per threshold).
    assert {k[2] for k in pipeline._reference_features} == {0.04, 0.015}


def test_a_non_positive_contrast_threshold_is_refused():
    with pytest.raises(ValueError, match="contrast_threshold"):
        PosePipeline(DATABASE, GEOMETRY).perceive(
            "top", CAMERA, np.zeros((480, 640, 3), np.uint8), [VIEW], contrast_threshold=0.0
        )
