"""Rolling B candidate parameter vectors of one skill through the dynamics model at once.

Every candidate starts from the same scene; at key pose k the gripper's particles sit at
the pose commanded before (the current pose for k = 0) in the layout recorded for that key
pose (:mod:`models.dynamics.gripper_layout`) and move rigidly to key pose k. This is exactly how
:func:`models.dynamics.transitions.episode_transitions` builds training transitions, so planning
and training see the same graph. Tensors only (no per-candidate Python), chunked so the
dense (B, N, N) distances of :func:`models.dynamics.graph.build_edges` stay within memory; the whole
rollout is differentiable with respect to the key poses (gradient-descent planning).

Key poses that do not depend on the parameters (transport's grasp and lift, the first 7 of
its 14) are the same for every candidate: that shared prefix is rolled once for the whole
batch and its outcome expanded, which is exact (each candidate's graph is built from its
own state alone, so a batch row never depends on the others). While a gradient is taken,
only the poses the primitive declares free of the parameters
(:attr:`skills.primitive.Primitive.parameter_free_poses`) are shared, and rolled without a
gradient: equal values alone need not mean equal (zero) dependence on the parameters.

After that prefix, the candidates that have not yet touched anything share one more thing.
A particle model forms gripper edges only within its reach (``gripper_reach_m``), so while
no object particle of a candidate lies within that reach of its gripper, the gripper
cannot change what it predicts for the objects: every such candidate still on the common
start trajectory has the same next state. That state is predicted once, from one of them,
and the others are rolled as before. This is exact, also for the gradient, which is zero
through an untouched step. Push's approach does not touch, so its first key pose is shared
by every candidate and its second by about half of them.
"""

from __future__ import annotations

import torch

from models.dynamics.transitions import TransitionBatch
from models.planning.scene import PlanningScene
from skills.geometry.batched_rotations import rotate_vector


def gripper_layouts_for(model: torch.nn.Module, labels: tuple[str, ...]) -> torch.Tensor:
    """The layouts (K + 1, G, 3) for the frames ``start`` and each key pose label.

    Raises:
        ValueError: The checkpoint has no layout for a label (trained on other key poses).
    """
    layouts = getattr(model, "gripper_layouts", {})
    missing = [label for label in ("start", *labels) if label not in layouts]
    if missing:
        raise ValueError(f"the checkpoint has no gripper layout for key poses {missing}")
    return torch.stack([layouts[label] for label in ("start", *labels)])


def rollout_candidates(
    model: torch.nn.Module,
    scene: PlanningScene,
    positions_m: torch.Tensor,
    quaternions_wxyz: torch.Tensor,
    layouts: torch.Tensor,
    *,
    chunk: int = 128,
    bfloat16: bool | None = None,
    share_prefix: bool = True,
    prefix_cache: dict | None = None,
    parameter_free_poses: int = 0,
) -> torch.Tensor:
    """Predicted object particles after all key poses, for each candidate.

    Args:
        model: A dynamics model (particle or object-level).
        scene: The start scene (M objects of P particles).
        positions_m: (B, K, 3) grip-site key poses.
        quaternions_wxyz: (B, K, 4).
        layouts: (K + 1, G, 3) gripper layouts (see :func:`gripper_layouts_for`).
        chunk: Candidates per model call.
        bfloat16: Run the networks' layers under bfloat16 autocast (positions, the graph
            and the rigid fits stay float32); None: as the model's weights are held
            (:func:`models.dynamics.training.load_planning_model` holds them in bfloat16
            only on a CPU with native bfloat16, :mod:`models.dynamics.precision`).
        share_prefix: Roll the key poses every candidate shares once (see the module
            docstring); False rolls every candidate through every key pose (the reference).
        prefix_cache: A dict kept by the caller for one model and one scene (one plan): the
            shared prefix's outcome is stored there by its key poses and reused by the
            plan's later batches (the same batch-of-one rollout, so the same values; not
            while a gradient is taken through poses that depend on the parameters).
        parameter_free_poses: How many leading key poses do not depend on the parameters
            (:attr:`skills.primitive.Primitive.parameter_free_poses`): shared, without a
            gradient, also while one is taken through the rest.

    Returns:
        (B, M, P, 3): the objects at the last key pose.
    """
    if bfloat16 is None:
        bfloat16 = next(model.parameters()).dtype == torch.bfloat16
    if not bfloat16 and next(model.parameters()).dtype != torch.float32:
        raise ValueError("this model holds bfloat16 weights (a planning model): roll it with bfloat16=True")
    differentiable = torch.is_grad_enabled() and (positions_m.requires_grad or quaternions_wxyz.requires_grad)
    prefix = shared_prefix_length(positions_m, quaternions_wxyz) if share_prefix else 0
    if differentiable or (prefix_cache is not None and parameter_free_poses):
        # Only the poses known not to depend on the parameters: rolled without a gradient,
        # and the part a plan's every batch shares (a batch of one "shares" all its poses).
        prefix = min(prefix, parameter_free_poses)
    dtype = torch.float32
    current = scene.object_particles[None]
    position = scene.gripper_position_m.to(dtype)[None]
    quaternion = scene.gripper_quaternion_wxyz.to(dtype)[None]
    key = None
    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bfloat16):
        if prefix:
            prefix_positions = positions_m[:1, :prefix].detach()  # no gradient: see above
            prefix_quaternions = quaternions_wxyz[:1, :prefix].detach()
            key = None
            if prefix_cache is not None:
                key = (prefix_positions.numpy().tobytes(), prefix_quaternions.numpy().tobytes())
            if key is not None and key in prefix_cache:
                current, position, quaternion = prefix_cache[key]
            else:
                with torch.no_grad():
                    current, position, quaternion = _roll(
                        model, scene, current, position, quaternion,
                        prefix_positions, prefix_quaternions, layouts[:prefix],
                    )  # fmt: skip
                if key is not None:
                    prefix_cache[key] = (current, position, quaternion)
        if prefix == positions_m.shape[1]:
            return current.expand(positions_m.shape[0], -1, -1, -1)
        untouched = None
        if share_prefix and getattr(model, "gripper_reach_m", None) is not None:
            # Keyed by where the candidates start (the prefix's key poses), the grad mode and
            # the dtype (the gradient path and float32 round differently): see the module
            # docstring.
            start_key = ("untouched", key if prefix else None, torch.is_grad_enabled(), bfloat16)
            untouched = (prefix_cache if prefix_cache is not None else {}, start_key)
        outputs = []
        for start in range(0, positions_m.shape[0], chunk):
            rows = slice(start, start + chunk)
            b = positions_m[rows].shape[0]
            final, _, _ = _roll(
                model, scene,
                current.expand(b, -1, -1, -1), position.expand(b, 3), quaternion.expand(b, 4),
                positions_m[rows, prefix:], quaternions_wxyz[rows, prefix:], layouts[prefix:],
                untouched=untouched,
            )  # fmt: skip
            outputs.append(final)
    return torch.cat(outputs)


def shared_prefix_length(positions_m: torch.Tensor, quaternions_wxyz: torch.Tensor) -> int:
    """How many leading key poses of (B, K, 3) / (B, K, 4) all B candidates share exactly."""
    with torch.no_grad():
        same = (positions_m == positions_m[:1]).all(-1).all(0) & (
            quaternions_wxyz == quaternions_wxyz[:1]
        ).all(-1).all(0)  # (K,)
        differs = (~same).nonzero()
    return int(differs[0]) if len(differs) else int(same.shape[0])


def _roll(
    model,
    scene: PlanningScene,
    current,
    position,
    quaternion,
    positions_m,
    quaternions_wxyz,
    layouts,
    untouched: tuple[dict, object] | None = None,
):
    """Rolls b candidates from ``current`` (b, M, P, 3) and the commanded gripper pose
    (b, 3) / (b, 4) through the key poses (b, k, 3) / (b, k, 4), ``layouts`` (k, G, 3)
    being the layout of the frame each key pose starts from.

    ``untouched``: (cache, start key) when every candidate starts from the same state and the
    model has a ``gripper_reach_m``: the next state of the candidates that have touched
    nothing so far is predicted once (see the module docstring) and kept in the cache under
    (start key, key pose) for the plan's later batches.

    Returns:
        The objects (b, M, P, 3) and the last commanded pose.
    """
    b, k = positions_m.shape[:2]
    dtype = torch.float32
    positions_m, quaternions_wxyz = positions_m.to(dtype), quaternions_wxyz.to(dtype)
    on_start = torch.ones(b, dtype=torch.bool) if untouched is not None and b > 1 else None
    for pose in range(k):
        layout = layouts[pose]  # (G, 3): the frame's finger layout
        gripper_now = position[:, None] + rotate_vector(quaternion[:, None], layout[None])
        target_position, target_quaternion = positions_m[:, pose], quaternions_wxyz[:, pose]
        gripper_planned = target_position[:, None] + rotate_vector(target_quaternion[:, None], layout[None])
        if on_start is not None:
            # The same distances the model's gripper edges are formed from (same call, same
            # shapes), so "out of reach" here is exactly "no gripper edge" there.
            with torch.no_grad():
                nearest_m = torch.cdist(current.reshape(b, -1, 3), gripper_now).amin(dim=(1, 2))
            on_start = on_start & (nearest_m > model.gripper_reach_m)
            if not bool(on_start.any()):
                on_start = None
        if on_start is None:
            current = _step(model, scene, current, gripper_now, gripper_planned)
        else:
            cache, start_key = untouched
            entry = (start_key, pose)
            if entry not in cache:
                first = int(on_start.nonzero()[0])
                one = slice(first, first + 1)
                cache[entry] = _step(
                    model, scene, current[one], gripper_now[one], gripper_planned[one]
                ).detach()
            shared = cache[entry].expand(b, -1, -1, -1)
            moving = (~on_start).nonzero().squeeze(1)
            if len(moving):
                rolled = _step(
                    model, scene, current.index_select(0, moving),
                    gripper_now.index_select(0, moving), gripper_planned.index_select(0, moving),
                )  # fmt: skip
                current = shared.index_copy(0, moving, rolled)
            else:
                current = shared
        position, quaternion = target_position, target_quaternion
    return current, position, quaternion


def _step(model, scene: PlanningScene, current, gripper_now, gripper_planned) -> torch.Tensor:
    """The objects (b, M, P, 3) after one key pose, from ``current`` (b, M, P, 3) with the
    gripper particles moving from ``gripper_now`` to ``gripper_planned`` (b, G, 3)."""
    b, m = current.shape[:2]
    # No padding objects: the models take any object count, and padding would only cost.
    valid = torch.ones(b, m, dtype=torch.bool)
    centres = current.mean(dim=2, keepdim=True)
    batch = TransitionBatch(
        object_particles=current,
        object_next=current,  # unused by the models' forward
        object_offsets=(current - centres) * valid[:, :, None, None],
        object_valid=valid,
        object_is_item=scene.object_is_item.expand(b, -1),
        fixture_particles=scene.fixture_particles.expand(b, -1, -1, -1),
        gripper_particles=gripper_now,
        gripper_motion=gripper_planned - gripper_now,
        gripper_next=gripper_planned,
        object_mass_kg=None if scene.object_mass_kg is None else scene.object_mass_kg.expand(b, -1),
    )
    objects, _ = model(batch, predict_gripper=False)
    return objects
