"""Primitives without the simulator: batched key poses, execution agreement, parameters."""

import math

import numpy as np
import pytest
import torch

from executive.config.loading import load_cell
from skills import registry
from skills.context import SkillContext
from skills.geometry.batched_rotations import quaternion_about_axis, quaternion_multiply, rotate_vector
from skills.parameter_spaces import ParameterError, ParameterSpace

PRIMITIVES = {name: registry.primitive(name) for name in registry.skill_names()}

CELL = load_cell("cell_configs/shelf_035.yaml")
SPACES = {step.skill: ParameterSpace.from_bounds(step.skill, step.bounds) for step in CELL.config.skills}


def _context(**overrides) -> SkillContext:
    values = dict(
        shelf_origin_in_world_m=torch.tensor([0.0, -0.05, 0.81], dtype=torch.float64),
        shelf_yaw_rad=torch.tensor(0.0, dtype=torch.float64),
        shelf_width_m=torch.tensor(0.35, dtype=torch.float64),
        shelf_depth_m=torch.tensor(0.25, dtype=torch.float64),
        lean_sign=torch.tensor(1.0, dtype=torch.float64),
        tallest_top_m=torch.tensor(0.27, dtype=torch.float64),
        stack_thickness_m=torch.tensor(0.12, dtype=torch.float64),
        free_start_m=torch.tensor(0.09, dtype=torch.float64),
        free_end_m=torch.tensor(0.175, dtype=torch.float64),
        item_center_in_world_m=torch.tensor([-0.28, 0.02, 0.82], dtype=torch.float64),
        item_yaw_rad=torch.tensor(0.02, dtype=torch.float64),
        item_size_m=torch.tensor([0.16, 0.26, 0.04], dtype=torch.float64),
        table_top_m=torch.tensor(0.8, dtype=torch.float64),
        table_edge_y_m=torch.tensor(0.15, dtype=torch.float64),
        hang_length_m=torch.tensor(0.23, dtype=torch.float64),
    )
    values.update({k: torch.tensor(v, dtype=torch.float64) for k, v in overrides.items()})
    return SkillContext(**values)


@pytest.mark.parametrize("skill", ["sweep", "push", "transport"])
def test_batched_key_poses_agree_with_the_executed_goal(skill):
    primitive, space = PRIMITIVES[skill], SPACES[skill]
    generator = torch.Generator().manual_seed(0)
    normalised = torch.rand(16, len(space.names), generator=generator, dtype=torch.float64) * 2 - 1
    physical = space.to_physical(normalised)
    batch = primitive.key_poses(_context(), physical)
    assert batch.positions_in_world_m.shape == (16, len(primitive.specs), 3)
    assert batch.quaternions_wxyz_in_world.shape == (16, len(primitive.specs), 4)
    norms = batch.quaternions_wxyz_in_world.norm(dim=-1)
    assert torch.allclose(norms, torch.ones_like(norms))
    for row in (0, 7, 15):
        params = dict(zip(space.names, physical[row].tolist()))
        goal = primitive.motion_goal(_context(), params, space.names, timeout_s=10.0)
        assert [pose.label for pose in goal.key_poses] == [spec.label for spec in primitive.specs]
        np.testing.assert_allclose(
            [p.position_in_world_m for p in goal.key_poses],
            batch.positions_in_world_m[row].numpy(),
            atol=1e-12,
        )
        np.testing.assert_allclose(
            [p.quaternion_wxyz_in_world for p in goal.key_poses],
            batch.quaternions_wxyz_in_world[row].numpy(),
            atol=1e-12,
        )


@pytest.mark.parametrize("skill", ["sweep", "push", "transport"])
def test_key_poses_are_differentiable_in_the_parameters(skill):
    primitive, space = PRIMITIVES[skill], SPACES[skill]
    normalised = torch.zeros(3, len(space.names), dtype=torch.float64, requires_grad=True)
    batch = primitive.key_poses(_context(), space.to_physical(normalised))
    batch.positions_in_world_m.sum().backward()
    assert normalised.grad is not None and torch.isfinite(normalised.grad).all()
    assert normalised.grad.abs().sum() > 0


def test_push_geometry():
    context = _context(item_yaw_rad=0.0)
    batch = PRIMITIVES["push"].key_poses(context, torch.tensor([[0.0, -0.15, 0.08]], dtype=torch.float64))
    start, end = batch.positions_in_world_m[0, 1], batch.positions_in_world_m[0, 2]
    np.testing.assert_allclose(
        start.numpy(), [-0.28, 0.02 - 0.15, 0.8 + 0.025], atol=1e-12
    )  # 25 mm floor on the push height
    np.testing.assert_allclose((end - start).numpy(), [0.0, 0.08, 0.0], atol=1e-12)
    # Fingers close along the item's x axis (the open fingers touch its end face twice).
    closing_axis = rotate_vector(
        batch.quaternions_wxyz_in_world[0, 1], torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64)
    )
    assert abs(float(closing_axis[0])) == pytest.approx(1.0)


def test_sweep_moves_towards_the_wall_the_objects_lean_on():
    params = torch.tensor([[0.1, 0.05, 0.12, 0.0]], dtype=torch.float64)
    for lean_sign in (1.0, -1.0):
        batch = PRIMITIVES["sweep"].key_poses(_context(lean_sign=lean_sign), params)
        enter, swept = batch.positions_in_world_m[0, 1], batch.positions_in_world_m[0, 2]
        assert float(swept[1] - enter[1]) == pytest.approx(-lean_sign * 0.12)
        assert float(enter[2]) == pytest.approx(0.81 + 0.05)


def test_transport_inserts_upright_and_releases_at_the_requested_height():
    primitive = PRIMITIVES["transport"]
    batch = primitive.key_poses(_context(), torch.tensor([[0.12, 0.02, 0.0, 0.0]], dtype=torch.float64))
    labels = [spec.label for spec in primitive.specs]
    release = batch.positions_in_world_m[0, labels.index("release")]
    assert float(release[2]) == pytest.approx(0.81 + 0.02 + 0.23)  # board + h + hang
    assert float(release[1]) == pytest.approx(-0.05 + 0.12)
    # At release the gripper points straight down with the item hanging below it.
    down = rotate_vector(
        batch.quaternions_wxyz_in_world[0, labels.index("release")],
        torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64),
    )
    assert float(down[2]) == pytest.approx(
        -math.cos(math.radians(20.0)), abs=1e-9
    )  # the approach yaw becomes a pitch
    withdraw = batch.positions_in_world_m[0, labels.index("withdraw")]
    assert (
        float(withdraw[2] - release[2]) > 0.1 and float(torch.linalg.norm(withdraw[:2] - release[:2])) < 1e-9
    )


def test_quaternion_helpers():
    q = quaternion_about_axis("z", torch.tensor(math.pi / 2, dtype=torch.float64))
    np.testing.assert_allclose(
        rotate_vector(q, torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64)).numpy(), [0, 1, 0], atol=1e-12
    )
    twice = quaternion_multiply(q, q)
    np.testing.assert_allclose(
        rotate_vector(twice, torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64)).numpy(),
        [-1, 0, 0],
        atol=1e-12,
    )


@pytest.mark.parametrize(
    "text, message",
    [
        ("x_m=0,y_m=-0.15", "missing parameter(s) ['d_m']"),
        ("x_m=0,y_m=-0.15,d_m=nan", "d_m must be a finite number"),
        ("x_m=0,y_m=-0.15,d_m=0.5", "d_m=0.5 outside the cell's bounds [0.02, 0.12]"),
        ("x_m=0,y_m=-0.15,d_m=0.05,z_m=1", "unknown parameter(s) ['z_m']"),
        ("x_m=0,y_m=-0.15,d_m=abc", "d_m must be a number (got 'abc')"),
        ("x_m=0,x_m=0,y_m=-0.15,d_m=0.05", "x_m given twice"),
    ],
)
def test_bad_parameters_are_rejected_with_one_line(text, message):
    with pytest.raises(ParameterError) as info:
        SPACES["push"].parse(text)
    assert message in str(info.value) and "\n" not in str(info.value)


def test_normalised_round_trip():
    space = SPACES["transport"]
    low, high = space.low_high()
    physical = (low + high) / 2 + 0.25 * (high - low)
    np.testing.assert_allclose(
        space.to_physical(space.to_normalised(physical)).numpy(), physical.numpy(), atol=1e-12
    )
    np.testing.assert_allclose(
        space.to_physical(torch.full((4,), -1.0, dtype=torch.float64)).numpy(), low.numpy()
    )


@pytest.mark.parametrize("skill", ["sweep", "push", "transport"])
def test_poses_declared_free_of_the_parameters_are(skill):
    """Contract: ``parameter_free_poses`` leading key poses equal for any parameters, with
    zero gradient (the planner shares them between candidates under a gradient)."""
    primitive, space = PRIMITIVES[skill], SPACES[skill]
    count = primitive.parameter_free_poses
    assert 0 <= count <= len(primitive.specs)
    generator = torch.Generator().manual_seed(0)
    normalised = torch.rand(5, len(space.names), generator=generator, dtype=torch.float64) * 2 - 1
    physical = space.to_physical(normalised).requires_grad_(True)
    poses = primitive.key_poses(_context(), physical)
    free = torch.cat(
        [
            poses.positions_in_world_m[:, :count].flatten(1),
            poses.quaternions_wxyz_in_world[:, :count].flatten(1),
        ],
        1,
    )
    assert torch.equal(free, free[:1].expand_as(free))
    if count:
        weights = torch.rand(free.shape, generator=generator, dtype=torch.float64)
        (gradient,) = torch.autograd.grad((free * weights).sum(), physical, allow_unused=True)
        assert gradient is None or torch.equal(gradient, torch.zeros_like(gradient))
    if count < len(primitive.specs):  # the next pose does depend on them
        rest = poses.positions_in_world_m[:, count]
        assert not torch.equal(rest, rest[:1].expand_as(rest))


def test_the_sweep_is_mirrored_with_the_lean_side_gripper_included():
    """Objects on the +y wall: the same motion mirrored about the shelf's centre plane, the
    gripper turned half a turn about its own axis (its fingers meet the stack from the other side)."""
    sweep, space = PRIMITIVES["sweep"], SPACES["sweep"]
    params = space.to_physical(torch.tensor([[0.6, -0.2, 0.1, 0.3]], dtype=torch.float64))
    mirrored_params = params * torch.tensor([-1.0, 1.0, 1.0, 1.0], dtype=torch.float64)
    left = sweep.key_poses(_context(lean_sign=1.0), params)
    right = sweep.key_poses(_context(lean_sign=-1.0, free_start_m=-0.09, free_end_m=-0.175), mirrored_params)
    centre_y = -0.05  # the shelf frame's origin in world y
    flip = torch.tensor([1.0, -1.0, 1.0], dtype=torch.float64)
    mirrored = (left.positions_in_world_m - torch.tensor([0, centre_y, 0])) * flip + torch.tensor(
        [0, centre_y, 0]
    )
    torch.testing.assert_close(right.positions_in_world_m[:, :4], mirrored[:, :4])  # the retreat is central
    fingers_left = rotate_vector(
        left.quaternions_wxyz_in_world, torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64)
    )
    fingers_right = rotate_vector(
        right.quaternions_wxyz_in_world, torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64)
    )
    torch.testing.assert_close(fingers_right[..., 0], -fingers_left[..., 0])  # turned half a turn
    approach_left = rotate_vector(
        left.quaternions_wxyz_in_world, torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)
    )
    approach_right = rotate_vector(
        right.quaternions_wxyz_in_world, torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)
    )
    torch.testing.assert_close(approach_right, approach_left * flip)  # the tilt mirrored
