"""The batched rollout: rolling the key poses all candidates share once changes nothing."""

from __future__ import annotations

import pytest
import torch

from models.dynamics.particle_gnn import GNNConfig, Normalisation, ParticleGNN
from models.planning.batched_rollout import rollout_candidates, shared_prefix_length
from models.planning.scene import PlanningScene

OBJECTS, PARTICLES, FIXTURES, GRIPPER = 3, 8, 2, 6


def _scene(generator: torch.Generator) -> PlanningScene:
    centres = torch.tensor([[0.0, 0.0, 0.05], [0.06, 0.0, 0.05], [0.0, 0.08, 0.02]])
    local = (torch.rand(OBJECTS, PARTICLES, 3, generator=generator) - 0.5) * 0.04
    fixtures = torch.rand(FIXTURES, PARTICLES, 3, generator=generator) * torch.tensor([0.2, 0.2, 0.0])
    return PlanningScene(
        names=("a", "b", "item"),
        object_particles=centres[:, None] + local,
        object_local_particles=local,
        object_is_item=torch.tensor([False, False, True]),
        object_upright_axis=torch.tensor([2, 2, 2]),
        fixture_particles=fixtures,
        gripper_position_m=torch.tensor([0.0, 0.0, 0.15]),
        gripper_quaternion_wxyz=torch.tensor([1.0, 0.0, 0.0, 0.0]),
        box_centres_m=centres,
        box_rotations=torch.eye(3).expand(OBJECTS, 3, 3),
        box_half_sizes_m=torch.full((OBJECTS, 3), 0.02),
    )


def _model() -> ParticleGNN:
    torch.manual_seed(0)
    config = GNNConfig(hidden=16, object_radius_m=0.1, gripper_radius_m=0.1, max_neighbours=4)
    model = ParticleGNN(
        config, Normalisation(offset_std_m=0.01, motion_std_m=0.01, gripper_motion_std_m=0.02)
    )
    return model.eval()


def _key_poses(generator: torch.Generator, candidates: int, shared: int, keys: int):
    """Key poses of which the first ``shared`` are the same for every candidate."""
    positions = torch.rand(candidates, keys, 3, generator=generator) * 0.1 + torch.tensor([0.0, 0.0, 0.03])
    positions[:, :shared] = positions[:1, :shared]
    quaternions = torch.nn.functional.normalize(
        torch.tensor([1.0, 0.0, 0.0, 0.0]) + 0.1 * torch.randn(candidates, keys, 4, generator=generator),
        dim=-1,
    )
    quaternions[:, :shared] = quaternions[:1, :shared]
    return positions, quaternions


def test_shared_prefix_length_counts_the_leading_key_poses_every_candidate_shares():
    generator = torch.Generator().manual_seed(1)
    for shared in (0, 2, 5):
        positions, quaternions = _key_poses(generator, 4, shared, 5)
        assert shared_prefix_length(positions, quaternions) == shared
    positions, quaternions = _key_poses(generator, 4, 3, 5)
    quaternions[2, 1] = quaternions[2, 1].flip(0)  # a different orientation alone breaks it
    assert shared_prefix_length(positions, quaternions) == 1


def test_sharing_the_prefix_gives_the_rollout_of_every_candidate_through_every_key_pose():
    generator = torch.Generator().manual_seed(2)
    scene, model = _scene(generator), _model()
    layouts = torch.rand(6, GRIPPER, 3, generator=generator) * 0.02
    for shared in (0, 3, 5):
        positions, quaternions = _key_poses(generator, 7, shared, 5)
        with torch.no_grad():
            fast = rollout_candidates(model, scene, positions, quaternions, layouts, chunk=3, bfloat16=False)
            reference = rollout_candidates(
                model, scene, positions, quaternions, layouts, chunk=3, bfloat16=False, share_prefix=False
            )
        assert fast.shape == (7, OBJECTS, PARTICLES, 3)
        assert torch.allclose(fast, reference, atol=1e-6), (shared, (fast - reference).abs().max())
        moved = (reference - scene.object_particles).abs().amax()
        assert moved > 1e-4  # the check is not vacuous: the objects did move


def test_a_gradient_through_several_candidates_reaches_each_of_them():
    generator = torch.Generator().manual_seed(3)
    scene, model = _scene(generator), _model()
    layouts = torch.rand(5, GRIPPER, 3, generator=generator) * 0.02
    positions, quaternions = _key_poses(generator, 3, 4, 4)  # every key pose shared by value
    positions = positions.clone().requires_grad_(True)
    rollout_candidates(model, scene, positions, quaternions, layouts, bfloat16=False).sum().backward()
    per_candidate = positions.grad.abs().sum((1, 2))
    assert bool((per_candidate > 0).all()), per_candidate  # not all routed to the first candidate


@pytest.mark.slow
def test_a_compiled_planning_model_rolls_out_what_the_eager_one_does():
    """``model.compile`` (inductor compiles the reference message passing): a 30-60 s compile."""
    generator = torch.Generator().manual_seed(2)
    scene, model = _scene(generator), _model().to(torch.bfloat16)
    layouts = torch.rand(6, GRIPPER, 3, generator=generator) * 0.02
    positions, quaternions = _key_poses(generator, 7, 0, 5)
    with torch.no_grad():
        eager = rollout_candidates(model, scene, positions, quaternions, layouts, chunk=3)
        model.compile_propagation()
        compiled = rollout_candidates(model, scene, positions, quaternions, layouts, chunk=3)
    moved = (eager - scene.object_particles).abs().amax()
    assert moved > 1e-4
    assert (compiled - eager).abs().max() < 0.05 * moved  # bfloat16 rounding, fused differently


def test_a_prefix_cache_reuses_the_shared_prefix_across_batches_and_changes_nothing():
    generator = torch.Generator().manual_seed(4)
    scene, model = _scene(generator), _model()
    layouts = torch.rand(6, GRIPPER, 3, generator=generator) * 0.02
    positions, quaternions = _key_poses(generator, 8, 3, 5)
    cache: dict = {}
    with torch.no_grad():
        for rows in (slice(0, 5), slice(5, 8)):  # two batches of one plan share one prefix
            cached = rollout_candidates(
                model, scene, positions[rows], quaternions[rows], layouts, bfloat16=False, prefix_cache=cache
            )
            fresh = rollout_candidates(
                model, scene, positions[rows], quaternions[rows], layouts, bfloat16=False
            )
            assert torch.equal(cached, fresh)
        assert len(cache) == 1
        other_positions, other_quaternions = _key_poses(generator, 4, 3, 5)  # another prefix
        rollout_candidates(
            model, scene, other_positions, other_quaternions, layouts, bfloat16=False, prefix_cache=cache
        )
    assert len(cache) == 2
    positions.requires_grad_(True)
    rollout_candidates(
        model, scene, positions[:1], quaternions[:1], layouts, bfloat16=False, prefix_cache=cache
    )
    assert len(cache) == 2  # never while a gradient is taken


@pytest.mark.parametrize("same_parameters", [False, True])
def test_poses_free_of_the_parameters_are_shared_under_a_gradient_with_the_same_values_and_gradient(
    same_parameters,
):
    """With ``same_parameters`` every candidate's poses are equal, the dependent ones too:
    only the declared count may be shared, or their gradient is lost."""
    generator = torch.Generator().manual_seed(5)
    scene, model = _scene(generator), _model()
    layouts = torch.rand(6, GRIPPER, 3, generator=generator) * 0.02
    fixed_positions, quaternions = _key_poses(generator, 6, 3, 5)
    if same_parameters:
        fixed_positions, quaternions = (
            fixed_positions[:1].expand(6, -1, -1),
            quaternions[:1].expand(6, -1, -1),
        )
    parameters = torch.rand(6, 1, 3, generator=generator, dtype=torch.float32) * 0.05
    if same_parameters:
        parameters = parameters[:1].expand(6, -1, -1).contiguous()

    def rollout(free: int, cache=None):
        leaf = parameters.clone().requires_grad_(True)
        positions = torch.cat([fixed_positions[:, :3], fixed_positions[:, 3:] + leaf], dim=1)  # last 2 depend
        out = rollout_candidates(
            model,
            scene,
            positions,
            quaternions,
            layouts,
            bfloat16=False,
            parameter_free_poses=free,
            prefix_cache=cache,
        )
        (out**2).sum().backward()
        return out.detach(), leaf.grad

    reference, reference_grad = rollout(0)
    cache: dict = {}
    for _ in range(2):  # the second from the cache
        shared, shared_grad = rollout(3, cache)
        assert torch.allclose(shared, reference, atol=1e-6)
        assert torch.allclose(shared_grad, reference_grad, atol=1e-6, rtol=1e-5)
    assert len(cache) == 1 and reference_grad.abs().sum() > 0


def test_candidates_whose_gripper_has_touched_nothing_share_one_prediction_and_change_nothing():
    """The gripper starts out of reach; half the candidates stay out of reach for one more key
    pose, the rest come close at once: sharing the untouched ones' prediction gives the same
    objects and the same gradient as rolling every candidate on its own."""
    generator = torch.Generator().manual_seed(6)
    scene, model = _scene(generator), _model()
    scene = PlanningScene(**{**scene.__dict__, "gripper_position_m": torch.tensor([0.0, 0.0, 0.45])})
    layouts = torch.rand(4, GRIPPER, 3, generator=generator) * 0.02
    positions, quaternions = _key_poses(generator, 8, 0, 3)
    positions[:4, 0, 2] = 0.40  # still far above the objects (reach 0.1 m)
    positions[4:, 0, 2] = 0.06  # among them
    cache: dict = {}
    with torch.no_grad():
        shared = rollout_candidates(
            model, scene, positions, quaternions, layouts, chunk=8, bfloat16=False, prefix_cache=cache
        )
        alone = rollout_candidates(
            model, scene, positions, quaternions, layouts, bfloat16=False, share_prefix=False
        )
    assert sorted(pose for (_, pose) in cache) == [0, 1]  # pose 0: every candidate; pose 1: four
    assert torch.equal(shared, alone)
    assert (alone[4:] - alone[:4]).abs().amax() > 1e-4  # those that came close moved differently

    def gradient(share: bool) -> torch.Tensor:
        wanted = positions.clone().requires_grad_(True)
        rollout_candidates(
            model, scene, wanted, quaternions, layouts, bfloat16=False, share_prefix=share
        ).square().sum().backward()
        return wanted.grad

    with_sharing, without = gradient(True), gradient(False)
    assert torch.equal(with_sharing, without)
    assert float(with_sharing[:, 1:].abs().sum()) > 0
