"""Which side the free space is on: the larger wall gap, the roll only on a tie."""

import math

import numpy as np
import pytest

from skills.geometry.rotations import matrix_to_quaternion, rotation_about
from skills.scene import ObjectState, SceneState, ShelfGeometry, lean_sign_of

SHELF = ShelfGeometry(
    position_in_world_m=(0.0, -0.05, 0.81), yaw_rad=0.0, width_m=0.35, depth_m=0.25, inner_height_m=0.40
)
SIZE_M = (0.16, 0.04, 0.26)


def _box(name: str, y_in_shelf: float, tilt_deg: float) -> ObjectState:
    """A box standing on the board; positive tilt (about the shelf's x) leans its top towards -y."""
    rotation = rotation_about("x", math.radians(tilt_deg))
    return ObjectState(
        name=name,
        role="shelf",
        size_m=SIZE_M,
        position_in_world_m=tuple(SHELF.to_world_frame(np.array([0.125, y_in_shelf, 0.13]))),
        quaternion_wxyz_in_world=tuple(matrix_to_quaternion(rotation)),
        upright_axis=2,
    )


def _scene(*objects):
    return SceneState(objects=tuple(objects), fixtures=(), shelf=SHELF, gripper=None, time_s=0.0)


def test_a_stack_leaning_on_the_negative_wall_has_its_free_space_on_positive_y():
    scene = _scene(*(_box(f"s{i}", -0.12 + 0.045 * i, 25.0) for i in range(3)))
    assert lean_sign_of(scene) == 1.0


def test_a_swept_stack_tipped_a_few_degrees_back_keeps_its_free_side():
    """The case that put the transport into the objects: upright at the -y wall, 3 deg towards +y."""
    scene = _scene(*(_box(f"s{i}", -0.15 + 0.041 * i, -3.0) for i in range(3)))
    assert lean_sign_of(scene) == 1.0


def test_the_mirror_image_is_minus_one():
    scene = _scene(*(_box(f"s{i}", 0.12 - 0.045 * i, -25.0) for i in range(3)))
    assert lean_sign_of(scene) == -1.0


@pytest.mark.parametrize(("tilt_deg", "sign"), [(4.0, 1.0), (-4.0, -1.0)])
def test_with_equal_gaps_the_roll_decides(tilt_deg, sign):
    assert lean_sign_of(_scene(_box("middle", 0.0, tilt_deg))) == sign


def test_no_shelf_objects_means_plus_one():
    assert lean_sign_of(_scene()) == 1.0


def test_a_tie_keeps_the_side_decided_earlier_in_the_run():
    """Thin, nearly upright objects in the middle of a roomy shelf: the gaps tie and the roll
    (1 deg either way) would flip the side between retries; the run's earlier decision holds."""
    towards_positive = _scene(_box("a", -0.02, -1.0), _box("b", 0.02, -1.0))  # tops lean to +y
    towards_negative = _scene(_box("a", -0.02, 1.0), _box("b", 0.02, 1.0))
    assert lean_sign_of(towards_positive) != lean_sign_of(towards_negative)  # the roll alone flips
    for previous in (1.0, -1.0):
        assert lean_sign_of(towards_positive, previous) == previous
        assert lean_sign_of(towards_negative, previous) == previous
    clear = _scene(*(_box(f"s{i}", -0.12 + 0.045 * i, 25.0) for i in range(3)))
    assert lean_sign_of(clear, previous=-1.0) == 1.0  # clear gaps still decide


def test_a_run_keeps_the_side_it_decided_first_even_when_the_gaps_later_say_otherwise():
    """After a failed sweep the objects can lie anywhere; the walls did not move. Re-reading the
    side then started the next attempt in the narrow gap by the lean wall."""
    from executive.cell.skills import CellSkills
    from executive.config.loading import load_cell
    from tests.cli_helpers import ROOT

    item = ObjectState(
        name="item",
        role="item",
        size_m=(0.2, 0.15, 0.03),
        position_in_world_m=(0.0, -0.3, 0.815),
        quaternion_wxyz_in_world=(1.0, 0.0, 0.0, 0.0),
        upright_axis=2,
    )
    first = _scene(*(_box(f"s{i}", -0.12 + 0.045 * i, 25.0) for i in range(3)), item)
    mirrored = _scene(*(_box(f"s{i}", 0.12 - 0.045 * i, -25.0) for i in range(3)), item)
    assert (lean_sign_of(first), lean_sign_of(mirrored)) == (1.0, -1.0)
    skills = CellSkills(load_cell(ROOT / "cell_configs" / "shelf_035.yaml"), robot=None, perceive=None)
    assert float(skills.context(first).lean_sign) == 1.0
    assert float(skills.context(mirrored).lean_sign) == 1.0
    fresh = CellSkills(skills.cell, robot=None, perceive=None)  # the next run decides anew
    assert float(fresh.context(mirrored).lean_sign) == -1.0
