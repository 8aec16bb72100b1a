"""The particle GNN's shared static node computes exactly what one node per static particle does."""

from __future__ import annotations

import pytest
import torch

from models.dynamics.particle_gnn import GNNConfig, Normalisation, ParticleGNN
from models.dynamics.transitions import TransitionBatch

BATCH, OBJECTS, PARTICLES, FIXTURES, GRIPPER = 3, 4, 6, 3, 5


def _batch(generator: torch.Generator) -> TransitionBatch:
    """Objects and fixtures within edge range of each other, with padding of both."""
    objects = torch.rand(BATCH, OBJECTS, PARTICLES, 3, generator=generator) * 0.08
    valid = torch.ones(BATCH, OBJECTS, dtype=torch.bool)
    valid[1, 3] = False  # a padding object
    objects[~valid] = 0.0
    fixtures = torch.rand(BATCH, FIXTURES, PARTICLES, 3, generator=generator) * 0.08
    fixtures[2, 2] = 0.0  # a padding fixture (all-zero particles)
    gripper = torch.rand(BATCH, GRIPPER, 3, generator=generator) * 0.08
    motion = (torch.rand(BATCH, GRIPPER, 3, generator=generator) - 0.5) * 0.02
    centres = objects.mean(2, keepdim=True)
    return TransitionBatch(
        object_particles=objects,
        object_next=objects,
        object_offsets=(objects - centres) * valid[:, :, None, None],
        object_valid=valid,
        object_is_item=torch.tensor([False, False, True, False]).expand(BATCH, -1),
        fixture_particles=fixtures,
        gripper_particles=gripper,
        gripper_motion=motion,
        gripper_next=gripper + motion,
    )


def _model(variant: str) -> ParticleGNN:
    torch.manual_seed(3)
    config = GNNConfig(
        variant=variant,
        hidden=16,
        object_radius_m=0.1,
        gripper_radius_m=0.1,
        max_neighbours=4,
        object_pooling=True,
    )
    normalisation = Normalisation(offset_std_m=0.01, motion_std_m=0.01, gripper_motion_std_m=0.02)
    return ParticleGNN(config, normalisation).eval()


@pytest.mark.parametrize("variant", ["ours", "robocraft"])
def test_one_shared_static_node_gives_the_per_particle_static_nodes_result(variant):
    batch, model = _batch(torch.Generator().manual_seed(4)), _model(variant)
    with torch.no_grad():
        objects, gripper = model(batch)
        reference_objects, reference_gripper = model(batch, shared_static=False)
    assert torch.allclose(objects, reference_objects, atol=1e-6), (objects - reference_objects).abs().max()
    assert torch.allclose(gripper, reference_gripper, atol=1e-6), (gripper - reference_gripper).abs().max()


def test_the_static_particles_do_reach_the_prediction_through_their_edges():
    """Not vacuous: moving the fixtures changes what ``ours`` predicts (dynamic-static edges),
    and changes nothing in RoboCraft (which has no such edges)."""
    batch = _batch(torch.Generator().manual_seed(4))
    moved = TransitionBatch(**{**batch.__dict__, "fixture_particles": batch.fixture_particles * 0.5})
    change = {}
    for variant in ("ours", "robocraft"):
        model = _model(variant)
        with torch.no_grad():
            objects, _ = model(batch)
            shifted, _ = model(moved)
        motion = (objects - batch.object_particles).abs().max()
        change[variant] = float((objects - shifted).abs().max() / motion)
    assert change["ours"] > 1e-4 and change["robocraft"] == 0.0, change


def test_the_gradient_through_the_shared_static_node_matches_the_reference():
    batch, model = _batch(torch.Generator().manual_seed(5)), _model("ours")
    gradients = []
    for shared in (True, False):
        model.zero_grad()
        objects, gripper = model(batch, shared_static=shared)
        ((objects - batch.object_particles) ** 2).sum().add((gripper**2).sum()).backward()
        gradients.append(torch.cat([p.grad.flatten() for p in model.parameters() if p.grad is not None]))
    assert torch.allclose(gradients[0], gradients[1], atol=1e-5, rtol=1e-4)


@pytest.mark.parametrize("variant", ["ours", "robocraft"])
def test_skipping_the_gripper_prediction_leaves_the_objects_exactly_as_they_were(variant):
    """Planning drops the last round's object-to-gripper edges (``predict_gripper=False``):
    the objects must not change at all, and the skipped edges must exist in this batch (or
    the test would pass vacuously)."""
    batch, model = _batch(torch.Generator().manual_seed(6)), _model(variant)
    calls = []
    propagate = model.propagate

    def spy(nodes, edges, *args, final_edges=None):
        calls.append((edges.shape[0], final_edges))
        return propagate(nodes, edges, *args, final_edges=final_edges)

    model.propagate = spy
    with torch.no_grad():
        objects, gripper = model(batch)
        planned, no_gripper = model(batch, predict_gripper=False)
    assert no_gripper is None and gripper is not None
    assert torch.equal(objects, planned)
    (all_edges, none), (same_edges, kept) = calls
    assert none is None and all_edges == same_edges and 0 < kept < all_edges, calls
