"""Camera model, face layout, homography and lifting on synthetic data (no simulator)."""

import math

import numpy as np
import pytest

from perception.camera_model import Intrinsics, PinholeCamera
from perception.faces import face_corners_in_object_m, face_size_m, image_corners_px
from perception.features import apply_homography, fit_homography
from perception.lifting import LiftError, check_quadrilateral, lift_in_shelf, lift_on_table
from skills.geometry.rotations import quaternion_to_matrix, rotation_about
from skills.scene import ShelfGeometry

TOP = PinholeCamera.from_look_at(
    (-0.28, 0.05, 1.50), (-0.28, 0.05, 0.80), Intrinsics.from_fov(320, 240, 45.0)
)
SIDE = PinholeCamera.from_look_at(
    (-0.20, -0.05, 0.86), (0.06, -0.05, 0.935), Intrinsics.from_fov(640, 480, 62.0)
)
SHELF = ShelfGeometry((0.0, -0.05, 0.81), 0.0, 0.35, 0.25, 0.40)


def test_intrinsics_from_fov():
    intrinsics = Intrinsics.from_fov(640, 480, 90.0)
    assert intrinsics.fy_px == pytest.approx(240.0)
    assert intrinsics.fx_px == intrinsics.fy_px
    assert (intrinsics.cx_px, intrinsics.cy_px) == (319.5, 239.5)


def test_look_at_point_projects_to_the_principal_point():
    for camera, look_at in ((TOP, (-0.28, 0.05, 0.80)), (SIDE, (0.06, -0.05, 0.935))):
        pixel = camera.project(np.array([look_at]))[0]
        assert pixel == pytest.approx([camera.intrinsics.cx_px, camera.intrinsics.cy_px], abs=1e-6)


def test_top_camera_image_up_is_world_x():
    # Straight down, image up is world +x and image right world -y (the simulator's rule).
    centre, ahead, left = TOP.project(np.array([[-0.28, 0.05, 0.8], [-0.18, 0.05, 0.8], [-0.28, 0.15, 0.8]]))
    assert ahead[1] < centre[1] and ahead[0] == pytest.approx(centre[0])
    assert left[0] < centre[0]


def test_rays_invert_projection_with_distortion():
    camera = PinholeCamera.from_look_at(
        (0.0, 0.0, 1.0),
        (0.3, 0.1, 0.0),
        Intrinsics(500, 505, 322, 238, 640, 480),
        (-0.2, 0.05, 0.001, -0.001, 0.0),
    )
    points = np.array([[0.3, 0.1, 0.0], [0.4, -0.1, 0.05], [0.2, 0.3, -0.1]])
    pixels = camera.project(points)
    plane_normal = np.array([0.0, 0.0, 1.0])
    for point, pixel in zip(points, pixels):
        lifted = camera.intersect_plane(pixel[None], point, plane_normal)[0]
        assert lifted == pytest.approx(point, abs=1e-6)


def test_plane_behind_the_camera_gives_nan():
    lifted = TOP.intersect_plane(np.array([[160.0, 120.0]]), np.array([0, 0, 2.0]), np.array([0, 0, 1.0]))
    assert np.isnan(lifted).all()


def test_face_layout_is_seen_from_outside():
    # Corners go top-left, top-right, bottom-right, bottom-left; right x down = -normal.
    corners = face_corners_in_object_m("-x", (0.2, 0.04, 0.3))
    assert np.allclose(corners[:, 0], -0.1)
    assert corners[0] == pytest.approx([-0.1, 0.02, 0.15])  # top-left: +y (right is -y), top
    assert face_size_m("-x", (0.2, 0.04, 0.3)) == (pytest.approx(0.04), pytest.approx(0.3))
    assert face_size_m("+z", (0.2, 0.25, 0.04)) == (pytest.approx(0.2), pytest.approx(0.25))


def _corners_px(camera, size_m, position, rotation, face):
    return camera.project(np.asarray(position) + face_corners_in_object_m(face, size_m) @ rotation.T)


@pytest.mark.parametrize("yaw_deg", [-3.0, 0.0, 2.5, 40.0])
def test_lift_on_table_recovers_x_y_yaw(yaw_deg):
    size = (0.19, 0.24, 0.045)
    rotation = rotation_about("z", math.radians(yaw_deg))
    position = np.array([-0.27, 0.03, 0.80 + size[2] / 2])
    lifted = lift_on_table(_corners_px(TOP, size, position, rotation, "+z"), TOP, size, 0.80)
    assert lifted.position_in_world_m == pytest.approx(position, abs=1e-6)
    assert math.degrees(lifted.angle_rad) == pytest.approx(yaw_deg, abs=1e-6)
    assert quaternion_to_matrix(np.array(lifted.quaternion_wxyz_in_world)) == pytest.approx(
        rotation, abs=1e-9
    )


@pytest.mark.parametrize("roll_deg", [0.0, 12.0, 28.0, -20.0])
def test_lift_in_shelf_recovers_y_z_roll(roll_deg):
    size = (0.16, 0.04, 0.27)
    rotation = rotation_about("x", math.radians(roll_deg))
    position = np.array([0.13, -0.12, 0.95])  # front face at shelf x 0.05
    corners = _corners_px(SIDE, size, position, rotation, "-x")
    lifted = lift_in_shelf(corners, SIDE, size, SHELF, (0.0, 0.09))
    assert lifted.position_in_world_m == pytest.approx(position, abs=1e-5)
    assert math.degrees(lifted.angle_rad) == pytest.approx(roll_deg, abs=1e-4)


def test_lift_in_shelf_holds_the_face_depth_to_its_range():
    size = (0.16, 0.04, 0.27)
    position = np.array([0.13, -0.12, 0.95])
    corners = _corners_px(SIDE, size, position, np.eye(3), "-x")
    # The true face depth (0.05) lies outside the allowed range: the range wins, and y, z
    # move along the corner rays accordingly rather than staying exact.
    lifted = lift_in_shelf(corners, SIDE, size, SHELF, (0.07, 0.09))
    assert lifted.position_in_world_m[0] == pytest.approx(0.07 + 0.08)


def test_lift_rejects_a_face_of_the_wrong_size():
    size = (0.19, 0.24, 0.045)
    position = np.array([-0.27, 0.03, 0.80 + size[2] / 2])
    corners = _corners_px(TOP, size, position, np.eye(3), "+z")
    with pytest.raises(LiftError, match="width lifts to"):
        lift_on_table(corners, TOP, (0.12, 0.24, 0.045), 0.80)


def test_folded_or_mirrored_quadrilaterals_are_rejected():
    square = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float)
    check_quadrilateral(square)
    with pytest.raises(LiftError, match="convex"):
        check_quadrilateral(square[[0, 2, 1, 3]])
    with pytest.raises(LiftError, match="mirrored"):
        check_quadrilateral(square[::-1])


def test_ransac_homography_survives_outliers():
    rng = np.random.default_rng(3)
    truth = np.array([[1.1, 0.2, 30.0], [-0.1, 0.9, 12.0], [1e-4, 2e-4, 1.0]])
    reference = rng.uniform(0, 200, size=(80, 2))
    image = apply_homography(truth, reference)
    image[:20] = rng.uniform(0, 300, size=(20, 2))  # a quarter are wrong matches
    fit = fit_homography(reference, image)
    assert fit is not None and fit.inlier_count >= 58
    corners = image_corners_px(200, 200)
    assert apply_homography(fit.homography, corners) == pytest.approx(
        apply_homography(truth, corners), abs=0.05
    )


def test_homography_needs_four_matches():
    assert fit_homography(np.zeros((3, 2)), np.zeros((3, 2))) is None
