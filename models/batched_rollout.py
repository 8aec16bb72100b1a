"""Rolling B candidate parameter vectors of one skill through the dynamics model at once.

Every candidate starts from the same scene; at key pose k the gripper's particles sit at
the pose commanded before (the current pose for k = 0) in the layout recorded for that key
pose (:mod:`models.gripper_layout`) and move rigidly to key pose k. This is exactly how
:func:`models.transitions.episode_transitions` builds training transitions, so planning
and training see the same graph. Tensors only (no per-candidate Python), chunked so the
dense (B, N, N) distances of :func:`models.graph.build_edges` stay within memory; the whole
rollout is differentiable with respect to the key poses (gradient-descent planning).
"""

from __future__ import annotations

import torch

from models.planning_scene import PlanningScene
from models.transitions import TransitionBatch
from skills.rotations import rotate_vector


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
    bfloat16: bool = True,
) -> torch.Tensor:
    """Predicted object particles after all key poses, for each candidate.

    Args:
        model: A dynamics model (particle or object-level).
        scene: The start scene (M objects of P particles).
        positions_m: (B, K, 3) grip-site key poses.
        quaternions_wxyz: (B, K, 4).
        layouts: (K + 1, G, 3) gripper layouts (see :func:`gripper_layouts_for`).
        chunk: Candidates per model call.
        bfloat16: Run the networks' layers in bfloat16 (these CPUs have AMX; positions,
            the graph and the rigid fits stay float32).

    Returns:
        (B, M, P, 3): the objects at the last key pose.
    """
    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bfloat16):
        outputs = [
            _rollout_chunk(
                model,
                scene,
                positions_m[start : start + chunk],
                quaternions_wxyz[start : start + chunk],
                layouts,
            )
            for start in range(0, positions_m.shape[0], chunk)
        ]
    return torch.cat(outputs)


def _rollout_chunk(model, scene: PlanningScene, positions_m, quaternions_wxyz, layouts) -> torch.Tensor:
    b, k = positions_m.shape[:2]
    m = scene.object_particles.shape[0]
    dtype = torch.float32
    positions_m, quaternions_wxyz = positions_m.to(dtype), quaternions_wxyz.to(dtype)
    # No padding objects: the models take any object count, and padding would only cost.
    is_item = scene.object_is_item
    fixtures = scene.fixture_particles
    current = scene.object_particles.expand(b, -1, -1, -1)
    commanded_position = scene.gripper_position_m.to(dtype).expand(b, 3)
    commanded_quaternion = scene.gripper_quaternion_wxyz.to(dtype).expand(b, 4)
    valid = torch.ones(b, m, dtype=torch.bool)
    for pose in range(k):
        layout = layouts[pose]  # (G, 3): the frame's finger layout
        gripper_now = commanded_position[:, None] + rotate_vector(commanded_quaternion[:, None], layout[None])
        target_position, target_quaternion = positions_m[:, pose], quaternions_wxyz[:, pose]
        gripper_planned = target_position[:, None] + rotate_vector(target_quaternion[:, None], layout[None])
        centres = current.mean(dim=2, keepdim=True)
        batch = TransitionBatch(
            object_particles=current,
            object_next=current,  # unused by the models' forward
            object_offsets=(current - centres) * valid[:, :, None, None],
            object_valid=valid,
            object_is_item=is_item.expand(b, -1),
            fixture_particles=fixtures.expand(b, -1, -1, -1),
            gripper_particles=gripper_now,
            gripper_motion=gripper_planned - gripper_now,
            gripper_next=gripper_planned,
        )
        current, _ = model(batch)
        commanded_position, commanded_quaternion = target_position, target_quaternion
    return current
