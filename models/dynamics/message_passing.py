"""The encode / propagate / decode core shared by the particle and object-level models.

Subclasses build their graph and features; this base owns the MLPs (their attribute names
are part of the checkpoint format) and one propagation routine: ``steps`` rounds of a
residual edge update on [edge, receiver, sender] and a residual node update on [node, sum
of incoming edges]. With ``pooling``, each round ends with a residual update of every node
that belongs to a group (a rigid object's particles) on [node, mean of its group]: the
particles of one rigid object share one motion, so this gives every particle what its
whole object senses (contact at one end, support at the other) in one hop instead of
several (the hierarchical root particles of DPI-Net serve the same purpose).

Without a gradient (planning, evaluation) :meth:`MessagePassingNetwork.propagate` runs a
fused path that computes the same thing with fewer passes over the edge tensors, which are
what a plan's time goes into (they are memory-bound on these CPUs):

- the receiver and sender terms of an edge's first layer are gathered and summed by one
  ``embedding_bag`` over a (2V, H) table, not two ``index_select`` and an add;
- each node's incoming sum is one ``embedding_bag`` over the edges sorted by receiver, not
  ``index_add_`` (measured 4-5x faster here for bfloat16; it accumulates in float32);
- a linear layer and the ReLU or residual add after it are one oneDNN call
  (``torch.ops.mkldnn._linear_pointwise``, the kernels inductor itself emits on CPU); the
  edge update's first layer, which adds the gathered node terms and then applies a ReLU,
  is a 1x1 convolution, oneDNN's only kernel here that takes both (:func:`_linear_add_relu`);
- the edge tensors are padded to one of a few row counts (:func:`padded_rows`): oneDNN
  builds a kernel ("primitive") for every new matrix shape, measured here at 0.8-1 ms a call
  against 0.05-1 ms for the product itself, and every graph has a different edge count, so
  without padding nearly every edge-sized layer paid that. Padding rows are computed and
  never summed into a node.

It agrees with the reference path to the rounding of the dtype it runs in (tested); with a
gradient the reference path runs, so training is unchanged.
"""

from __future__ import annotations

import functools

import torch
from torch import nn

from models.dynamics.precision import native_bfloat16


def _mlp_tail(tail: nn.Sequential, pre: torch.Tensor) -> torch.Tensor:
    """``tail(pre)`` for the [ReLU, Linear, ReLU, Linear] after an MLP's first layer, with the
    ReLUs in place (``pre`` is overwritten; no copy of an edge-sized tensor per ReLU)."""
    return tail[3](torch.relu_(tail[1](torch.relu_(pre))))


def _fused_linear(x: torch.Tensor, layer: nn.Linear, then: str = "none", other: torch.Tensor | None = None):
    """``layer(x)`` followed by ``then`` (``"none"``, ``"relu"``, or ``"add"`` of ``other``) in
    one oneDNN call, in ``x``'s dtype (weights cast to it; no autocast here)."""
    weight = layer.weight.to(x.dtype)
    bias = None if layer.bias is None else layer.bias.to(x.dtype)
    if then == "add":
        return torch.ops.mkldnn._linear_pointwise.binary(x, other.to(x.dtype), weight, bias, "add")
    return torch.ops.mkldnn._linear_pointwise(x, weight, bias, then, [], "")


def _fused_mlp(block: nn.Sequential, x: torch.Tensor, residual: torch.Tensor | None = None) -> torch.Tensor:
    """``block(x)`` (+ ``residual``) for an :func:`mlp`, each ReLU fused into its layer."""
    x = _fused_linear(_fused_linear(x, block[0], "relu"), block[2], "relu")
    return _fused_linear(x, block[4], "none" if residual is None else "add", residual)


def _linear_add_relu(x: torch.Tensor, other: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """``relu(x @ weight.T + other)`` for (N, I) ``x`` and (N, O) ``other``, in one oneDNN call.

    NB: oneDNN's linear takes one post-op here (the add), so the ReLU would be another pass
    over an edge-sized tensor (5 % of a plan); its 1x1 convolution takes both. The rows are
    the pixels of a (1, I, N, 1) channels-last image, which is the same memory as (N, I), so
    nothing is copied. Measured here: the same time as the linear alone, and the same values
    as linear-then-ReLU at widths 32 and 64 (one bfloat16 rounding apart in places at 48).
    """
    rows, inputs = x.shape
    outputs = weight.shape[0]
    if rows == 0:  # a graph without edges (nothing within reach): oneDNN refuses empty images
        return torch.relu(other)
    image = x.view(1, rows, 1, inputs).permute(0, 3, 1, 2)
    added = other.view(1, rows, 1, outputs).permute(0, 3, 1, 2)
    kernel = weight.reshape(outputs, inputs, 1, 1).contiguous(memory_format=torch.channels_last)
    result = torch.ops.mkldnn._convolution_pointwise.binary(
        image, added, kernel, None, [0, 0], [1, 1], [1, 1], 1, "add", None, "relu", [], ""
    )
    return result.permute(0, 2, 3, 1).reshape(rows, outputs)


def fused_path_available(dtype: torch.dtype = torch.float32) -> bool:
    """Whether this torch build has the oneDNN fused linear and convolution kernels the
    fused path uses, for ``dtype`` on this CPU (bfloat16 ones only where it is native:
    :func:`models.dynamics.precision.native_bfloat16`)."""
    return (
        torch.backends.mkldnn.is_available()
        and hasattr(torch.ops.mkldnn, "_linear_pointwise")
        and hasattr(torch.ops.mkldnn, "_convolution_pointwise")
        and (dtype != torch.bfloat16 or native_bfloat16())
    )


def padded_rows(rows: int) -> int:
    """``rows`` rounded up to a multiple of 1/16 of its next power of two (at least 64): at
    most 1/16 more rows, 16 shapes per doubling, so oneDNN's kernel cache keeps hitting."""
    step = max(64, (1 << max(rows - 1, 1).bit_length()) // 16)
    return -(-rows // step) * step


def _pad_rows(tensor: torch.Tensor, rows: int) -> torch.Tensor:
    """``tensor`` with zero rows appended up to ``rows``."""
    missing = rows - tensor.shape[0]
    return tensor if missing == 0 else torch.cat([tensor, tensor.new_zeros(missing, *tensor.shape[1:])])


class _ReceiverSum:
    """Sums edge rows (E, H) into their receivers (V, H) with one ``embedding_bag``: the
    edges sorted by receiver (stable) form one bag per node (empty bags give zeros)."""

    def __init__(self, receivers: torch.Tensor, nodes: int, order: torch.Tensor | None = None):
        if order is None:
            # The same (stable) order from int32 keys: a stable sort of 50k int64 keys took
            # 1.3 ms here, of int32 ones 0.6 ms.
            keys = receivers.to(torch.int32) if nodes < 2**31 else receivers
            order = torch.argsort(keys, stable=True)
        self.order = order
        counts = torch.bincount(receivers, minlength=nodes)
        self.offsets = counts.cumsum(0) - counts

    def prefix(self, receivers: torch.Tensor, edges: int, nodes: int) -> _ReceiverSum:
        """The same for the first ``edges`` edges only (the order filtered, not re-sorted)."""
        return _ReceiverSum(receivers[:edges], nodes, self.order[self.order < edges])

    def __call__(self, rows: torch.Tensor) -> torch.Tensor:
        return nn.functional.embedding_bag(self.order, rows, self.offsets, mode="sum")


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
        edge count). Inference only (planning). Inductor compiles the reference path and does
        its own fusion (it cannot lower the fused path's oneDNN calls); a one-time compile of
        5-30 s on first use, and a plan's first new batch shapes recompile once. Measured
        against the reference path before the fused one existed: 1.1-1.7x; against the fused
        path it has not been measured."""
        self.propagate = torch.compile(
            functools.partial(type(self).propagate, self, fused=False), dynamic=True
        )

    def propagate(
        self,
        nodes: torch.Tensor,
        edges: torch.Tensor,
        receivers: torch.Tensor,
        senders: torch.Tensor,
        groups: torch.Tensor | None = None,
        group_count: int = 0,
        final_edges: int | None = None,
        fused: bool | None = None,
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
            final_edges: Update only the first ``final_edges`` edges in the last round: the
                caller puts last the edges whose receivers' outputs it will not read (their
                last-round messages reach nothing else), so those outputs are stale and every
                other one is exact. None updates every edge. Honoured only without a gradient:
                under autograd the slice measured slower than updating every edge (gradient
                descent plans 1.25x slower: new kernel shapes, the slice's backward).
            fused: Run the fused path (see the module docstring); None: whenever no
                gradient is being recorded and this torch build has the kernels for the
                dtype it would run in (autocast's, else the weights').

        Returns:
            Shape (V, outputs).
        """
        if fused is None:
            fused = not torch.is_grad_enabled() and fused_path_available(self._compute_dtype())
        if fused:
            return self._propagate_fused(nodes, edges, receivers, senders, groups, group_count, final_edges)
        real_edges = edges.shape[0]
        if torch.is_grad_enabled() and not self.training:
            # Gradient-descent planning: pad the edge rows as the fused path does, so oneDNN's
            # kernel cache keeps hitting in the forward and the backward pass (every step's
            # graph has a new edge count). Padding rows are never summed into a node, so no
            # gradient flows through them. Training (and every no-gradient call) is unchanged.
            rows = padded_rows(real_edges)
            edges = _pad_rows(edges, rows)
            receivers, senders = _pad_rows(receivers, rows), _pad_rows(senders, rows)
        node_latent = self.node_encoder(nodes)
        edge_latent = _mlp_tail(self.edge_encoder[1:], self.edge_encoder[0](edges))
        if self.group_updates is not None and groups is not None:
            member = groups >= 0
            member_index = member.nonzero(as_tuple=True)[0]
            member_group = groups[member_index]
            count = torch.zeros(group_count, 1, dtype=nodes.dtype, device=nodes.device)
            count.index_add_(0, member_group, torch.ones_like(member_group, dtype=nodes.dtype).unsqueeze(-1))
        steps = len(self.edge_updates)
        for step, (edge_update, node_update) in enumerate(zip(self.edge_updates, self.node_updates)):
            if step == steps - 1 and final_edges is not None and not torch.is_grad_enabled():
                edge_latent = edge_latent[:final_edges]
                receivers, senders = receivers[:final_edges], senders[:final_edges]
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
            incoming = torch.zeros_like(node_latent).index_add_(
                0, receivers[:real_edges], edge_latent[:real_edges]
            )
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

    def _compute_dtype(self) -> torch.dtype:
        """The dtype the layers run in: autocast's where it is on, else the weights'."""
        if torch.is_autocast_enabled("cpu"):
            return torch.get_autocast_dtype("cpu")
        return self.decoder[0].weight.dtype

    def _propagate_fused(self, nodes, edges, receivers, senders, groups, group_count, final_edges):
        """:meth:`propagate`'s fused path (no gradient): the same rounds, fewer passes."""
        dtype = self._compute_dtype()
        with torch.autocast("cpu", enabled=False):
            count = nodes.shape[0]
            rows = padded_rows(edges.shape[0])
            node_latent = _fused_mlp(self.node_encoder, nodes.to(dtype))
            edge_latent = _fused_mlp(self.edge_encoder, _pad_rows(edges.to(dtype), rows))
            # Row 2v of the table is node v's receiver term, row 2v + 1 its sender term.
            pairs = _pad_rows(torch.stack([2 * receivers, 2 * senders + 1], dim=1), rows)
            into_receivers = _ReceiverSum(receivers, count)  # real edges only: padding is never summed
            if self.group_updates is not None and groups is not None:
                member_index = (groups >= 0).nonzero(as_tuple=True)[0]
                member_group = groups[member_index]
                # The particle model's members are already sorted (graph-major, then object).
                ordered = bool((member_group[1:] >= member_group[:-1]).all())
                into_groups = _ReceiverSum(
                    member_group, group_count, torch.arange(len(member_group)) if ordered else None
                )
                count_per_group = torch.bincount(member_group, minlength=group_count).clamp_min(1)
            steps = len(self.edge_updates)
            hidden = node_latent.shape[-1]
            for step, (edge_update, node_update) in enumerate(zip(self.edge_updates, self.node_updates)):
                if step == steps - 1 and final_edges is not None:
                    kept = padded_rows(final_edges)
                    edge_latent, pairs = edge_latent[:kept], pairs[:kept]
                    into_receivers = into_receivers.prefix(receivers, final_edges, count)
                first = edge_update[0]
                weight = first.weight.to(dtype)
                node_weight = torch.cat([weight[:, hidden : 2 * hidden], weight[:, 2 * hidden :]])  # (2H, H)
                node_bias = torch.cat([first.bias.to(dtype), torch.zeros_like(first.bias, dtype=dtype)])
                table = nn.functional.linear(node_latent, node_weight, node_bias).reshape(2 * count, hidden)
                pre = nn.functional.embedding_bag(pairs, table, mode="sum")
                pre = _linear_add_relu(edge_latent, pre, weight[:, :hidden])
                pre = _fused_linear(pre, edge_update[2], "relu")
                edge_latent = _fused_linear(pre, edge_update[4], "add", edge_latent)
                incoming = into_receivers(edge_latent)
                node_latent = _fused_mlp(node_update, torch.cat([node_latent, incoming], dim=-1), node_latent)
                if self.group_updates is not None and groups is not None:
                    members = node_latent.index_select(0, member_index)
                    pooled = into_groups(members) / count_per_group.unsqueeze(-1).to(dtype)
                    update = _fused_mlp(
                        self.group_updates[step],
                        torch.cat([members, pooled.index_select(0, member_group)], dim=-1),
                    )
                    node_latent.index_add_(0, member_index, update)  # a fresh tensor: in place
            return _fused_mlp(self.decoder, node_latent)
