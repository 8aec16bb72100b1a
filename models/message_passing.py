"""The encode / propagate / decode core shared by the particle and object-level models.

Subclasses build their graph and features; this base owns the MLPs (their attribute names
are part of the checkpoint format) and one propagation routine: ``steps`` rounds of a
residual edge update on [edge, receiver, sender] and a residual node update on [node, sum
of incoming edges].
"""

from __future__ import annotations

import torch
from torch import nn


def mlp(inputs: int, hidden: int, outputs: int) -> nn.Sequential:
    """Three-layer MLP with ReLU."""
    return nn.Sequential(
        nn.Linear(inputs, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, outputs)
    )


class MessagePassingNetwork(nn.Module):
    """Encoders, ``steps`` propagation rounds and a decoder.

    Args:
        node_features: Input width of a node.
        edge_features: Input width of an edge.
        hidden: Width of every layer.
        steps: Propagation rounds.
        outputs: Decoder output width per node.
    """

    def __init__(self, node_features: int, edge_features: int, hidden: int, steps: int, outputs: int):
        super().__init__()
        self.node_encoder = mlp(node_features, hidden, hidden)
        self.edge_encoder = mlp(edge_features, hidden, hidden)
        self.edge_updates = nn.ModuleList([mlp(3 * hidden, hidden, hidden) for _ in range(steps)])
        self.node_updates = nn.ModuleList([mlp(2 * hidden, hidden, hidden) for _ in range(steps)])
        self.decoder = mlp(hidden, hidden, outputs)

    def propagate(
        self, nodes: torch.Tensor, edges: torch.Tensor, receivers: torch.Tensor, senders: torch.Tensor
    ) -> torch.Tensor:
        """Decoded node outputs.

        Args:
            nodes: Node features (V, node_features), all graphs of a batch flattened.
            edges: Edge features (E, edge_features).
            receivers: Shape (E,), flat receiver index of each edge.
            senders: Shape (E,), flat sender index of each edge.

        Returns:
            Shape (V, outputs).
        """
        node_latent = self.node_encoder(nodes)
        edge_latent = self.edge_encoder(edges)
        for edge_update, node_update in zip(self.edge_updates, self.node_updates):
            edge_latent = edge_latent + edge_update(
                torch.cat([edge_latent, node_latent[receivers], node_latent[senders]], dim=-1)
            )
            incoming = torch.zeros_like(node_latent).index_add_(0, receivers, edge_latent)
            node_latent = node_latent + node_update(torch.cat([node_latent, incoming], dim=-1))
        return self.decoder(node_latent)
