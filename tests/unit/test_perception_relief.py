"""Objects that are no cuboid: reference reliefs, 3D reference points, the RANSAC PnP fit."""

import math

import cv2
import numpy as np
import pytest

from perception.camera_model import Intrinsics, PinholeCamera
from perception.faces import FACES, face_size_m, reference_points_in_object_m
from perception.features import fit_pose_ransac
from perception.object_database import ObjectDatabase, ObjectEntry
from perception.pipeline import CellGeometry, ObjectView, PosePipeline
from skills.geometry.rotations import rotation_about
from skills.scene import ShelfGeometry

CAMERA = PinholeCamera.from_look_at(
    (-0.28, 0.05, 1.50), (-0.28, 0.05, 0.80), Intrinsics.from_fov(640, 480, 45.0)
)
GEOMETRY = CellGeometry(
    table_top_height_m=0.80, shelf=ShelfGeometry((0.0, -0.05, 0.81), 0.0, 0.35, 0.25, 0.40)
)
# A jug lying on the table: its top is a half cylinder (radius 4 cm, axis along y), so its
# +z face's surface falls up to 4 cm behind the bounding face towards x = +-4 cm.
SIZE = (0.08, 0.24, 0.05)
RADIUS_M = 0.04
PIXELS_PER_M = 2000.0
WIDTH_PX, HEIGHT_PX = (int(round(v * PIXELS_PER_M)) for v in face_size_m("+z", SIZE))


def _relief() -> np.ndarray:
    x_m = ((np.arange(WIDTH_PX) + 0.5) / WIDTH_PX - 0.5) * SIZE[0]
    # NB: measured along the reference camera's ray, which is the normal to within 3 deg
    # here; the test builds its scene from the same rays, so it is exact for the test.
    row = RADIUS_M - np.sqrt(np.clip(RADIUS_M**2 - x_m**2, 0, None))
    return np.repeat(row[None, :].astype(np.float32), HEIGHT_PX, axis=0)


def _pattern(seed: int, width: int, height: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    image = np.full((height, width, 3), 128, np.uint8)
    for _ in range(int(width * height / 250)):
        centre = (int(rng.integers(0, width)), int(rng.integers(0, height)))
        colour = tuple(int(v) for v in rng.integers(0, 256, 3))
        cv2.circle(image, centre, int(rng.integers(3, 12)), colour, -1)
    return image


REFERENCE = _pattern(5, WIDTH_PX, HEIGHT_PX)
RELIEF = _relief()


def test_flat_relief_gives_the_face_plane_and_depth_goes_along_the_ray():
    centre_px = np.array([[(WIDTH_PX - 1) / 2, (HEIGHT_PX - 1) / 2]])
    flat = np.zeros((HEIGHT_PX, WIDTH_PX), np.float32)
    on_plane = reference_points_in_object_m("+z", SIZE, (WIDTH_PX, HEIGHT_PX), centre_px, flat, 1.0)
    assert on_plane[0] == pytest.approx([0.0, 0.0, SIZE[2] / 2], abs=1e-6)
    deep = np.full_like(flat, 0.01)
    behind = reference_points_in_object_m("+z", SIZE, (WIDTH_PX, HEIGHT_PX), centre_px, deep, 1.0)
    assert behind[0] == pytest.approx([0.0, 0.0, SIZE[2] / 2 - 0.01], abs=1e-6)
    # Off centre, the point stays on the reference camera's ray through its plane point.
    corner_px = np.array([[0.0, 0.0]])
    camera = np.array([0.0, 0.0, SIZE[2] / 2 + 1.0])
    a = reference_points_in_object_m("+z", SIZE, (WIDTH_PX, HEIGHT_PX), corner_px, flat, 1.0)[0]
    b = reference_points_in_object_m("+z", SIZE, (WIDTH_PX, HEIGHT_PX), corner_px, deep, 1.0)[0]
    assert np.linalg.norm(np.cross(a - camera, b - camera)) == pytest.approx(0.0, abs=1e-9)
    assert b[2] == pytest.approx(SIZE[2] / 2 - 0.01, abs=1e-9)
    nan = np.full_like(flat, np.nan)
    assert np.isnan(
        reference_points_in_object_m("+z", SIZE, (WIDTH_PX, HEIGHT_PX), corner_px, nan, 1.0)
    ).all()


def test_ransac_pnp_recovers_a_pose_through_outliers():
    rng = np.random.default_rng(2)
    points = rng.uniform(-0.05, 0.05, size=(60, 3))
    rotation = rotation_about("z", 0.3) @ rotation_about("x", 0.2)
    translation = np.array([0.02, -0.01, 0.5])
    world = (
        points @ rotation.T + translation
    ) @ CAMERA.rotation_camera_to_world.T + CAMERA.position_in_world_m
    image = CAMERA.project(world)
    image[:15] = rng.uniform(0, 480, size=(15, 2))  # a quarter are wrong matches
    fit = fit_pose_ransac(points, image, CAMERA.intrinsics.matrix(), np.zeros(5))
    assert fit is not None
    found_rotation, found_translation, inliers = fit
    assert inliers[15:].all() and inliers.sum() <= 47
    assert found_translation == pytest.approx(translation, abs=1e-4)
    assert found_rotation == pytest.approx(rotation, abs=1e-4)
    assert fit_pose_ransac(points[:5], image[:5], CAMERA.intrinsics.matrix(), np.zeros(5)) is None


def _scene(position, yaw_deg) -> np.ndarray:
    """The jug's curved top splatted into a camera image, nearest surface last."""
    rows, columns = np.mgrid[0:HEIGHT_PX, 0:WIDTH_PX]
    pixels = np.stack([columns.ravel(), rows.ravel()], axis=1).astype(float)
    points = reference_points_in_object_m("+z", SIZE, (WIDTH_PX, HEIGHT_PX), pixels, RELIEF, 1.0)
    world = np.asarray(position) + points @ rotation_about("z", math.radians(yaw_deg)).T
    projected = np.round(CAMERA.project(world)).astype(int)
    image = _pattern(99, 640, 480) // 3 + 60
    order = np.argsort(world[:, 2])  # lower first: the top of the curve overwrites
    colours = REFERENCE.reshape(-1, 3)
    for index in order:
        u, v = projected[index]
        if 0 <= u < 640 and 0 <= v < 480:
            image[v, u] = colours[index]
    return image


def test_a_curved_top_face_is_found_with_its_relief():
    assert np.isfinite(RELIEF).all() and FACES["+z"].normal == (0, 0, 1)
    position = (-0.20, 0.03, 0.80 + SIZE[2] / 2)
    image = _scene(position, yaw_deg=3.0)
    view = ObjectView("item", "jug", "item", SIZE, 1, "+z", "table")
    entry = ObjectEntry("jug", SIZE, {"+z": REFERENCE}, PIXELS_PER_M, {"+z": RELIEF}, 1.0)
    detection = (
        PosePipeline(ObjectDatabase({"jug": entry}), GEOMETRY)
        .perceive("top", CAMERA, image, [view])
        .detections[0]
    )
    assert detection.found, detection.reason
    assert detection.inliers >= 30
    error_mm = 1000 * np.linalg.norm(np.subtract(detection.state.position_in_world_m, position))
    assert error_mm < 2.0
    assert math.degrees(detection.angle_rad) == pytest.approx(3.0, abs=0.5)


def test_reliefs_survive_the_database_round_trip(tmp_path):
    relief = RELIEF.copy()
    relief[:, :3] = np.nan  # no surface there
    entry = ObjectEntry("jug", SIZE, {"+z": REFERENCE}, PIXELS_PER_M, {"+z": relief}, 1.0)
    ObjectDatabase({"jug": entry}).save(tmp_path)
    loaded = ObjectDatabase.load(tmp_path).entry("jug")
    assert loaded.reference_distance_m == 1.0
    assert np.array_equal(np.isnan(loaded.reliefs_m["+z"]), np.isnan(relief))
    finite = np.isfinite(relief)
    assert np.abs(loaded.reliefs_m["+z"][finite] - relief[finite]).max() <= 0.5e-4
