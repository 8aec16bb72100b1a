"""The encode / propagate / decode core shared by the particle and object-level models.

Subclasses build their graph and features; this base owns the MLPs (their attribute names
are part of the checkpoint format) and one propagation routine: ``steps`` rounds of a
residual edge update on [edge, receiver, sender] and a residual node update on [node, sum
of incoming edges]. With ``pooling``, each round ends with a residual update of every node
that belongs to a group (a rigid object's particles) on [node, mean of its group]: the
particles of one rigid object share one motion, so this gives every particle what its
whole object senses (contact at one end, support at the other) in one hop instead of
several (the hierarchical root particles of DPI-Net serve the same purpose).
"""

from __future__ import annotations

import torch
from torch import nn


def _mlp_tail(tail: nn.Sequential, pre: torch.Tensor) -> torch.Tensor:
    """``tail(pre)`` for the [ReLU, Linear, ReLU, Linear] after an MLP's first layer, with the
    ReLUs in place (``pre`` is overwritten; no copy of an edge-sized tensor per ReLU)."""
    return tail[3](torch.relu_(tail[1](torch.relu_(pre))))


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

    def __init__(
        self,
        node_features: int,
        edge_features: int,
        hidden: int,
        steps: int,
        outputs: int,
        pooling: bool = False,
    ):
        super().__init__()
        self.node_encoder = mlp(node_features, hidden, hidden)
        self.edge_encoder = mlp(edge_features, hidden, hidden)
        self.edge_updates = nn.ModuleList([mlp(3 * hidden, hidden, hidden) for _ in range(steps)])
        self.node_updates = nn.ModuleList([mlp(2 * hidden, hidden, hidden) for _ in range(steps)])
        self.decoder = mlp(hidden, hidden, outputs)
        self.group_updates = (
            nn.ModuleList([mlp(2 * hidden, hidden, hidden) for _ in range(steps)]) if pooling else None
        )

    def compile_propagation(self) -> None:
        """``torch.compile`` :meth:`propagate` for this instance (dynamic shapes: any batch and
        edge count). Inference only (planning): 1.1-1.7x faster after a one-time compile of
        5-30 s on first use (less when inductor's on-disk cache is warm; a plan's first new
        batch shapes recompile once); results agree with the eager path to bf16 rounding."""
        self.propagate = torch.compile(self.propagate, dynamic=True)

    def propagate(
        self,
        nodes: torch.Tensor,
        edges: torch.Tensor,
        receivers: torch.Tensor,
        senders: torch.Tensor,
        groups: torch.Tensor | None = None,
        group_count: int = 0,
    ) -> torch.Tensor:
        """Decoded node outputs.

        Args:
            nodes: Node features (V, node_features), all graphs of a batch flattened.
            edges: Edge features (E, edge_features).
            receivers: Shape (E,), flat receiver index of each edge.
            senders: Shape (E,), flat sender index of each edge.
            groups: Shape (V,), the group (0 .. group_count - 1) of each node, -1 for none;
                used only by a network built with ``pooling``.
            group_count: Number of groups.

        Returns:
            Shape (V, outputs).
        """
        node_latent = self.node_encoder(nodes)
        edge_latent = _mlp_tail(self.edge_encoder[1:], self.edge_encoder[0](edges))
        if self.group_updates is not None and groups is not None:
            member = groups >= 0
            member_index = member.nonzero(as_tuple=True)[0]
            member_group = groups[member_index]
            count = torch.zeros(group_count, 1, dtype=nodes.dtype, device=nodes.device)
            count.index_add_(0, member_group, torch.ones_like(member_group, dtype=nodes.dtype).unsqueeze(-1))
        for step, (edge_update, node_update) in enumerate(zip(self.edge_updates, self.node_updates)):
            # NB: the first layer on [edge, receiver, sender] is split into its three blocks so
            # the node blocks are applied once per node, not once per edge (same result).
            # The bias rides on the per-node receiver term; the per-edge sums are in place.
            first, rest = edge_update[0], edge_update[1:]
            hidden = node_latent.shape[-1]
            weight = first.weight
            from_receiver = nn.functional.linear(node_latent, weight[:, hidden : 2 * hidden], first.bias)
            from_sender = nn.functional.linear(node_latent, weight[:, 2 * hidden :])
            pre = nn.functional.linear(edge_latent, weight[:, :hidden])
            pre += from_receiver.index_select(0, receivers)
            pre += from_sender.index_select(0, senders)
            edge_latent = edge_latent + _mlp_tail(rest, pre)
            incoming = torch.zeros_like(node_latent).index_add_(0, receivers, edge_latent)
            node_latent = node_latent + node_update(torch.cat([node_latent, incoming], dim=-1))
            if self.group_updates is not None and groups is not None:
                members = node_latent[member_index]
                pooled = torch.zeros(
                    group_count, members.shape[-1], dtype=members.dtype, device=members.device
                )
                pooled = pooled.index_add_(0, member_group, members) / count.clamp_min(1)
                update = self.group_updates[step](torch.cat([members, pooled[member_group]], dim=-1))
                node_latent = node_latent.index_add(0, member_index, update)
        return self.decoder(node_latent)
