"""The success check on hand-made scenes: inside/outside, upright/tilted."""

import math

import numpy as np
import pytest

from executive.success_check import check_success
from skills.geometry.rotations import matrix_to_quaternion, rotation_about
from skills.scene import ObjectState, SceneState, ShelfGeometry

SHELF = ShelfGeometry(
    position_in_world_m=(0.0, -0.05, 0.81), yaw_rad=0.0, width_m=0.35, depth_m=0.25, inner_height_m=0.40
)
BOOK_SIZE_M = (0.16, 0.04, 0.28)


def _book(
    name="book", *, y_in_shelf=0.0, x_in_shelf=0.125, tilt_deg=0.0, about="x", role="shelf", lift_m=0.0
):
    rotation = rotation_about(about, math.radians(tilt_deg))
    centre_in_shelf = np.array([x_in_shelf, y_in_shelf, BOOK_SIZE_M[2] / 2 + lift_m])
    # A tilted book standing on the board: raise it so its lowest corner stays on the board.
    corners = (
        np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        * np.array(BOOK_SIZE_M)
        / 2
    ) @ rotation.T
    centre_in_shelf[2] = -corners[:, 2].min() + lift_m
    return ObjectState(
        name=name,
        role=role,
        size_m=BOOK_SIZE_M,
        position_in_world_m=tuple(SHELF.to_world_frame(centre_in_shelf)),
        quaternion_wxyz_in_world=tuple(matrix_to_quaternion(rotation)),
        upright_axis=2,
    )


def _scene(*objects):
    return SceneState(objects=tuple(objects), fixtures=(), shelf=SHELF, gripper=None, time_s=0.0)


def test_upright_objects_inside_succeed():
    report = check_success(
        _scene(_book("a", y_in_shelf=-0.1), _book("b", y_in_shelf=0.1)),
        max_tilt_deg=10,
        in_shelf_margin_m=0.01,
    )
    assert report.success
    assert [v.name for v in report.objects] == ["a", "b"]
    assert all(v.in_shelf and v.upright and v.tilt_deg < 1e-6 for v in report.objects)


@pytest.mark.parametrize("tilt_deg, upright", [(9.9, True), (10.1, False), (25.0, False)])
def test_tilt_threshold_about_shelf_axis(tilt_deg, upright):
    verdict = check_success(
        _scene(_book(tilt_deg=tilt_deg)), max_tilt_deg=10, in_shelf_margin_m=0.01
    ).objects[0]
    assert verdict.tilt_deg == pytest.approx(tilt_deg, abs=1e-6)
    assert verdict.upright is upright
    assert verdict.in_shelf


def test_tipping_towards_the_opening_counts_as_tilt():
    verdict = check_success(
        _scene(_book(tilt_deg=15.0, about="y")), max_tilt_deg=10, in_shelf_margin_m=0.05
    ).objects[0]
    assert verdict.tilt_deg == pytest.approx(15.0, abs=1e-6)
    assert not verdict.upright


def test_yaw_does_not_count_as_tilt():
    verdict = check_success(
        _scene(_book(tilt_deg=40.0, about="z")), max_tilt_deg=10, in_shelf_margin_m=0.05
    ).objects[0]
    assert verdict.tilt_deg == pytest.approx(0.0, abs=1e-6)


def test_object_lying_flat_is_not_upright():
    verdict = check_success(_scene(_book(tilt_deg=90.0)), max_tilt_deg=10, in_shelf_margin_m=0.01).objects[0]
    assert verdict.tilt_deg == pytest.approx(90.0, abs=1e-6)
    assert not verdict.success


@pytest.mark.parametrize(
    "x_in_shelf, y_in_shelf, inside",
    [
        (0.125, 0.0, True),
        (0.08 - 0.009, 0.0, True),  # front face 9 mm out of the opening: within the 10 mm margin
        (0.08 - 0.02, 0.0, False),  # 20 mm out of the front
        (0.125, 0.175 - 0.02 + 0.015, False),  # side face 15 mm through the +y wall plane
        (0.125, -(0.175 - 0.02) - 0.005, True),  # 5 mm past the -y wall plane: within margin
        (-0.3, 0.0, False),  # on the table in front of the shelf
    ],
)
def test_in_shelf_with_margin(x_in_shelf, y_in_shelf, inside):
    verdict = check_success(
        _scene(_book(x_in_shelf=x_in_shelf, y_in_shelf=y_in_shelf)), max_tilt_deg=10, in_shelf_margin_m=0.01
    ).objects[0]
    assert verdict.in_shelf is inside
    assert verdict.success is inside


def test_object_above_the_inner_height_is_outside():
    verdict = check_success(_scene(_book(lift_m=0.15)), max_tilt_deg=10, in_shelf_margin_m=0.01).objects[0]
    assert not verdict.in_shelf
    assert verdict.protrusion_m == pytest.approx(0.28 + 0.15 - 0.40, abs=1e-9)


def test_one_bad_object_fails_the_cell_and_is_named():
    report = check_success(
        _scene(_book("good", y_in_shelf=-0.1), _book("bad", y_in_shelf=0.1, tilt_deg=30)),
        max_tilt_deg=10,
        in_shelf_margin_m=0.01,
    )
    assert not report.success
    assert {v.name: v.success for v in report.objects} == {"good": True, "bad": False}


def test_empty_scene_is_not_a_success():
    assert not check_success(_scene(), max_tilt_deg=10, in_shelf_margin_m=0.01).success


def test_rotated_shelf_frame():
    shelf = ShelfGeometry(
        position_in_world_m=(0.3, 0.2, 0.9),
        yaw_rad=math.radians(90),
        width_m=0.3,
        depth_m=0.2,
        inner_height_m=0.4,
    )
    inside_point = shelf.to_world_frame(np.array([[0.1, 0.0, 0.1]]))
    assert np.allclose(inside_point, [[0.3, 0.3, 1.0]])
    assert shelf.protrusion_m(inside_point) == 0.0
    assert shelf.protrusion_m(shelf.to_world_frame(np.array([[0.1, 0.2, 0.1]]))) == pytest.approx(0.05)


def test_item_upright_axis_is_its_long_axis():
    # The flat item lying on the table (long axis y horizontal) is 90 deg from upright;
    # stood on its end (long axis vertical) it is upright.
    lying = ObjectState(
        "item", "item", (0.2, 0.28, 0.04), (0.1, 0.0, 0.95), (1.0, 0.0, 0.0, 0.0), upright_axis=1
    )
    standing_rotation = rotation_about("x", math.radians(90))
    standing = ObjectState(
        "item",
        "item",
        (0.2, 0.28, 0.04),
        (0.1, 0.0, 0.95),
        tuple(matrix_to_quaternion(standing_rotation)),
        upright_axis=1,
    )
    assert lying.tilt_deg() == pytest.approx(90.0)
    assert standing.tilt_deg() == pytest.approx(0.0, abs=1e-6)
