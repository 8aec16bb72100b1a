"""The fused inference path of message passing computes what the reference path does."""

from __future__ import annotations

import pytest
import torch

from models.dynamics.message_passing import MessagePassingNetwork, fused_path_available

pytestmark = pytest.mark.skipif(not fused_path_available(), reason="this torch build has no oneDNN")

NODES, EDGES, HIDDEN = 40, 300, 16


def _graph(generator: torch.Generator, *, shuffled_groups: bool):
    """Random features and edges; some nodes receive nothing, groups cover some nodes."""
    nodes = torch.randn(NODES, 5, generator=generator)
    edges = torch.randn(EDGES, 4, generator=generator)
    receivers = torch.randint(0, NODES - 5, (EDGES,), generator=generator)  # the last 5 receive none
    senders = torch.randint(0, NODES, (EDGES,), generator=generator)
    groups = torch.full((NODES,), -1)
    groups[: NODES // 2] = torch.arange(NODES // 2) // 4  # 5 groups of 4
    if shuffled_groups:
        groups[: NODES // 2] = groups[: NODES // 2][torch.randperm(NODES // 2, generator=generator)]
    return nodes, edges, receivers, senders, groups, 5


def _network(pooling: bool) -> MessagePassingNetwork:
    torch.manual_seed(0)
    return MessagePassingNetwork(5, 4, HIDDEN, 3, 3, pooling=pooling).eval()


@pytest.mark.parametrize("pooling", [False, True])
@pytest.mark.parametrize("shuffled_groups", [False, True])
@pytest.mark.parametrize("final_edges", [None, 200])
def test_the_fused_path_matches_the_reference_in_float32(pooling, shuffled_groups, final_edges):
    graph = _graph(torch.Generator().manual_seed(1), shuffled_groups=shuffled_groups)
    network = _network(pooling)
    with torch.no_grad():
        fused = network.propagate(*graph, final_edges=final_edges, fused=True)
        reference = network.propagate(*graph, final_edges=final_edges, fused=False)
    assert fused.shape == (NODES, 3)
    assert torch.allclose(fused, reference, atol=1e-5, rtol=1e-5), (fused - reference).abs().max()
    assert reference.abs().max() > 1e-2  # not vacuous: the network produces something


@pytest.mark.skipif(
    not fused_path_available(torch.bfloat16), reason="this CPU has no native bfloat16 (AVX-512 BF16 or AMX)"
)
def test_the_fused_path_matches_the_reference_in_bfloat16_to_its_rounding():
    graph = _graph(torch.Generator().manual_seed(2), shuffled_groups=False)
    network = _network(True).to(torch.bfloat16)
    exact = _network(True)
    with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16):
        fused = network.propagate(*graph, fused=True).float()
        reference = network.propagate(*graph, fused=False).float()
    with torch.no_grad():
        float32 = exact.propagate(*graph, fused=False)
    scale = float32.abs().max()
    # Both bfloat16 paths sit within bfloat16's rounding (8 bits of mantissa, a few layers deep)
    # of the float32 result, and the fused one (float32 accumulation of sums) no further off.
    assert (reference - float32).abs().max() < 0.02 * scale
    assert (fused - float32).abs().max() < 0.02 * scale


def test_recording_a_gradient_takes_the_reference_path_and_reaches_the_weights():
    graph = _graph(torch.Generator().manual_seed(3), shuffled_groups=False)
    network = _network(True)
    output = network.propagate(*graph)  # grad enabled: the reference path, differentiable
    output.square().sum().backward()
    assert network.edge_updates[0][0].weight.grad is not None
    assert network.edge_updates[0][0].weight.grad.abs().max() > 0
