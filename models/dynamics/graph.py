"""Particle graphs: batched radius edges with a neighbour cap (no per-sample Python loops).

Nodes of one scene: the particles of the dynamic objects, of the static fixtures (table
top, shelf parts) and of the gripper, each with a kind (:data:`DYNAMIC`, :data:`STATIC`,
:data:`GRIPPER`), an object index and a validity flag (padding is invalid). Dynamic and
gripper particles receive messages; static ones only send them (they are never predicted).

Relations (edge types) and the radius that forms them:

====================  ==================================  ==========================
relation              receiver <- sender                  radius
====================  ==================================  ==========================
``INTRA_OBJECT``      dynamic <- dynamic, same object     ``object_radius_m``
``INTER_OBJECT``      dynamic <- dynamic, other object    ``object_radius_m``
``DYNAMIC_STATIC``    dynamic <- static                   ``object_radius_m``
``GRIPPER_OBJECT``    dynamic <- gripper                  ``gripper_radius_m``
``OBJECT_GRIPPER``    gripper <- dynamic                  ``gripper_radius_m``
====================  ==================================  ==========================

Each receiver keeps at most ``max_neighbours`` senders *per relation*, the nearest. NB: one
cap shared by all relations let a particle's own object's neighbours (a few cm away) crowd
out every gripper and fixture sender (tens of cm away), so contact was rarely seen. Dense
(B, N, N) distances are computed once per batch; memory is B * N^2 floats (planning
batches are chunked by the caller).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

DYNAMIC, STATIC, GRIPPER = 0, 1, 2
INTRA_OBJECT, INTER_OBJECT, DYNAMIC_STATIC, GRIPPER_OBJECT, OBJECT_GRIPPER = range(5)
RELATIONS = 5


@dataclass(frozen=True)
class EdgeSet:
    """Edges of a batch of graphs, flattened.

    Attributes:
        batch: Shape (E,), which graph each edge belongs to.
        receivers: Shape (E,), receiver node index within its graph.
        senders: Shape (E,), sender node index within its graph.
        relation: Shape (E,), relation type (see the module table).
    """

    batch: torch.Tensor
    receivers: torch.Tensor
    senders: torch.Tensor
    relation: torch.Tensor


def build_edges(
    positions: torch.Tensor,
    kind: torch.Tensor,
    object_index: torch.Tensor,
    valid: torch.Tensor,
    *,
    object_radius_m: float,
    gripper_radius_m: float,
    max_neighbours: int,
    dynamic_static: bool = True,
) -> EdgeSet:
    """Radius edges of a batch of particle graphs.

    Args:
        positions: Shape (B, N, 3), metres.
        kind: Shape (N,) or (B, N): DYNAMIC, STATIC or GRIPPER.
        object_index: Shape (N,) or (B, N): the object each particle belongs to.
        valid: Shape (B, N): False for padding.
        object_radius_m: Radius of object-object and dynamic-static relations.
        gripper_radius_m: Radius of gripper-object relations.
        max_neighbours: Cap on senders per receiver and relation.
        dynamic_static: Form dynamic-static edges (RoboCraft does not).

    Returns:
        The flattened edges.
    """
    batch_size, nodes, _ = positions.shape
    kind = kind.expand(batch_size, nodes)
    object_index = object_index.expand(batch_size, nodes)
    receiver_kind, sender_kind = kind[:, :, None], kind[:, None, :]
    same_object = object_index[:, :, None] == object_index[:, None, :]

    relation = torch.full((batch_size, nodes, nodes), -1, dtype=torch.long, device=positions.device)
    dynamic_receiver = receiver_kind == DYNAMIC
    relation = torch.where(dynamic_receiver & (sender_kind == DYNAMIC) & same_object, INTRA_OBJECT, relation)
    relation = torch.where(dynamic_receiver & (sender_kind == DYNAMIC) & ~same_object, INTER_OBJECT, relation)
    if dynamic_static:
        relation = torch.where(dynamic_receiver & (sender_kind == STATIC), DYNAMIC_STATIC, relation)
    relation = torch.where(dynamic_receiver & (sender_kind == GRIPPER), GRIPPER_OBJECT, relation)
    relation = torch.where((receiver_kind == GRIPPER) & (sender_kind == DYNAMIC), OBJECT_GRIPPER, relation)

    radius = torch.where(relation >= GRIPPER_OBJECT, gripper_radius_m, object_radius_m)
    distance = torch.cdist(positions, positions)
    eye = torch.eye(nodes, dtype=torch.bool, device=positions.device)[None]
    allowed = (relation >= 0) & (distance <= radius) & valid[:, :, None] & valid[:, None, :] & ~eye
    distance = torch.where(allowed, distance, torch.full_like(distance, float("inf")))
    k = min(max_neighbours, nodes)
    pieces = []
    for relation_type in range(RELATIONS):
        of_type = torch.where(relation == relation_type, distance, torch.full_like(distance, float("inf")))
        nearest, senders = torch.topk(of_type, k, dim=-1, largest=False)  # (B, N, k)
        batch_index, receiver_index, slot = torch.isfinite(nearest).nonzero(as_tuple=True)
        sender_index = senders[batch_index, receiver_index, slot]
        pieces.append(
            (batch_index, receiver_index, sender_index, torch.full_like(batch_index, relation_type))
        )
    batch_index, receiver_index, sender_index, relation_index = (torch.cat(part) for part in zip(*pieces))
    return EdgeSet(batch=batch_index, receivers=receiver_index, senders=sender_index, relation=relation_index)


def _nearest(distance: torch.Tensor, k: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(batch, row, column) of the k nearest finite entries per row of (B, R, C) distances,
    ordered by batch, row, then distance (``torch.topk``'s order).

    NB: ``topk`` costs about 10 ns per entry here (CPU), whether or not it is finite, so
    it runs only on the rows with a finite entry (a radius leaves most rows of the gripper
    relations empty): each row's result is its own, so the edges are the same, in the same
    order.
    """
    batch, rows, columns = distance.shape
    k = min(k, columns)
    if k == 0 or rows == 0 or batch == 0:
        empty = torch.zeros(0, dtype=torch.long, device=distance.device)
        return empty, empty, empty
    flat = distance.reshape(batch * rows, columns)
    reached = (flat.amin(dim=-1) < float("inf")).nonzero().squeeze(1)  # rows with a finite entry
    if len(reached) < batch * rows:
        flat = flat.index_select(0, reached)
    nearest, column = torch.topk(flat, k, dim=-1, largest=False)
    finite = torch.isfinite(nearest)
    row = finite.nonzero()[:, 0]
    if len(reached) < batch * rows:
        row = reached.index_select(0, row)
    # masked_select: the same entries in the same (row-major) order as column[row, slot].
    return torch.div(row, rows, rounding_mode="floor"), row % rows, column.masked_select(finite)


def _particles_per_block(object_index: torch.Tensor) -> int:
    """P if ``object_index`` (D,) is 0 x P, 1 x P, ... (each object one block of P), else 0."""
    count = len(object_index)
    if count == 0:
        return 0
    objects = int(object_index[-1]) + 1
    if objects <= 0 or count % objects:
        return 0
    per = count // objects
    expected = torch.arange(objects, device=object_index.device).repeat_interleave(per)
    return per if torch.equal(object_index, expected) else 0


def build_edges_blocked(
    dynamic_m: torch.Tensor,
    dynamic_object: torch.Tensor,
    dynamic_valid: torch.Tensor,
    static_m: torch.Tensor,
    static_valid: torch.Tensor,
    gripper_m: torch.Tensor,
    *,
    object_radius_m: float,
    gripper_radius_m: float,
    max_neighbours: int,
    dynamic_static: bool = True,
) -> EdgeSet:
    """The edges :func:`build_edges` forms, for graphs whose nodes are ordered by kind.

    Nodes are numbered dynamic (D), then static (S), then gripper (G). Distances are
    computed only between kinds that can form a relation (never static receivers, never
    static-static or gripper-gripper pairs), so this is the fast path for training and
    planning; :func:`build_edges` is the reference it is tested against.

    Args:
        dynamic_m: (B, D, 3) dynamic particles.
        dynamic_object: (D,) object index of each dynamic particle.
        dynamic_valid: (B, D) bool.
        static_m: (B, S, 3) static particles.
        static_valid: (B, S) bool.
        gripper_m: (B, G, 3) gripper particles (all valid).
        object_radius_m, gripper_radius_m, max_neighbours, dynamic_static: As in
            :func:`build_edges`.

    Returns:
        The edges, grouped by relation in the order of the module table (the
        ``OBJECT_GRIPPER`` edges last: :meth:`models.dynamics.particle_gnn.ParticleGNN.forward`
        relies on it to skip them).
    """
    d, s = dynamic_m.shape[1], static_m.shape[1]
    inf = float("inf")
    pieces = []

    def add(block: tuple, receiver_offset: int, sender_offset: int, relation: int) -> None:
        batch_index, receivers, senders = block
        pieces.append(
            (
                batch_index,
                receivers + receiver_offset,
                senders + sender_offset,
                torch.full_like(batch_index, relation),
            )
        )

    distance = torch.cdist(dynamic_m, dynamic_m)
    pair_valid = dynamic_valid[:, :, None] & dynamic_valid[:, None, :]
    same = dynamic_object[:, None] == dynamic_object[None, :]
    eye = torch.eye(d, dtype=torch.bool, device=dynamic_m.device)
    close = (distance <= object_radius_m) & pair_valid & ~eye
    per = _particles_per_block(dynamic_object)
    if per:
        # Each object's particles are one block of ``per``: its intra-object candidates are
        # the (per, per) diagonal block of each graph's distances (the same values), and
        # topk over ``per`` columns, not all d, costs d / per times less.
        objects = d // per
        block = distance.view(-1, objects, per, objects, per).diagonal(dim1=1, dim2=3).permute(0, 3, 1, 2)
        block_close = close.view(-1, objects, per, objects, per).diagonal(dim1=1, dim2=3).permute(0, 3, 1, 2)
        graph_object, row, column = _nearest(
            torch.where(block_close, block, inf).reshape(-1, per, per), max_neighbours
        )
        graph = torch.div(graph_object, objects, rounding_mode="floor")
        first = (graph_object % objects) * per  # the object's first particle
        add((graph, first + row, first + column), 0, 0, INTRA_OBJECT)
    else:
        add(_nearest(torch.where(close & same, distance, inf), max_neighbours), 0, 0, INTRA_OBJECT)
    add(_nearest(torch.where(close & ~same, distance, inf), max_neighbours), 0, 0, INTER_OBJECT)
    if dynamic_static and s:
        distance = torch.cdist(dynamic_m, static_m)
        close = (distance <= object_radius_m) & dynamic_valid[:, :, None] & static_valid[:, None, :]
        add(_nearest(torch.where(close, distance, inf), max_neighbours), 0, d, DYNAMIC_STATIC)
    distance = torch.cdist(dynamic_m, gripper_m)
    close = (distance <= gripper_radius_m) & dynamic_valid[:, :, None]
    add(_nearest(torch.where(close, distance, inf), max_neighbours), 0, d + s, GRIPPER_OBJECT)
    transposed = torch.where(close, distance, inf).transpose(1, 2)
    add(_nearest(transposed, max_neighbours), d + s, 0, OBJECT_GRIPPER)
    batch_index, receivers, senders, relation = (torch.cat(part) for part in zip(*pieces))
    return EdgeSet(batch=batch_index, receivers=receivers, senders=senders, relation=relation)
