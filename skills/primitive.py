"""What every behavior primitive is: a parameter space and a batched key-pose function.

A primitive turns (context, parameters) into K end-effector key poses. The function is
batched and differentiable (torch): planners call :meth:`Primitive.key_poses` on a batch of
B parameter vectors; execution calls :meth:`Primitive.motion_goal`, which runs the very
same function on one vector and attaches each pose's static execution settings (gripper
command, speed, tolerance), so what is planned and what is executed cannot drift apart.

Gripper orientations are built from ``DOWN``: the grip site's z axis pointing down, its x
axis (the fingers' closing axis) along world +y.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import torch

from skills.context import SkillContext
from skills.robot import GripperCommand, KeyPose, KeyPoseSettings, MotionGoal
from skills.rotations import quaternion_about_axis, quaternion_from_matrix_constant, quaternion_multiply

DOWN_WXYZ = quaternion_from_matrix_constant([[0, 1, 0], [1, 0, 0], [0, 0, -1]])
"""Gripper pointing down, fingers closing along world y (the arm's home orientation)."""

DOWN_FINGERS_ALONG_X_WXYZ = quaternion_multiply(
    quaternion_about_axis("z", torch.tensor(torch.pi / 2, dtype=torch.float64)), DOWN_WXYZ
)
"""Gripper pointing down, fingers closing along world x."""


def via(label: str, gripper: GripperCommand, **settings: float | bool) -> KeyPoseSettings:
    """A via point: loose tolerance, no need to come to rest."""
    return KeyPoseSettings(label, gripper, tolerance_m=0.02, tolerance_rad=0.1, must_rest=False, **settings)


def press(
    label: str, gripper: GripperCommand, *, max_speed_m_s: float, gain: float, timeout_s: float
) -> KeyPoseSettings:
    """A slow contact segment that presses on (gain > 1) and may stop short of its pose."""
    return KeyPoseSettings(
        label,
        gripper,
        max_speed_m_s=max_speed_m_s,
        timeout_s=timeout_s,
        required=False,
        gain=gain,
        must_rest=False,
    )


@dataclass(frozen=True)
class KeyPoseBatch:
    """Key poses of B parameter vectors.

    Attributes:
        positions_in_world_m: Shape (B, K, 3), grip-site targets.
        quaternions_wxyz_in_world: Shape (B, K, 4).
    """

    positions_in_world_m: torch.Tensor
    quaternions_wxyz_in_world: torch.Tensor


class Primitive(ABC):
    """A behavior primitive; subclasses define ``name``, ``specs`` and ``key_poses``."""

    name: str
    specs: tuple[KeyPoseSettings, ...]
    free_motion_poses: int = 0
    """How many leading key poses the gripper must reach without touching anything (the
    approach before the first intended contact); planners reject candidates whose gripper
    would already be inside an object or fixture there."""
    parameter_free_poses: int = 0
    """How many leading key poses do not depend on the parameters at all (transport's grasp
    and lift): the same for every candidate, with zero gradient. Planners roll them once
    per plan, also while differentiating through the rest (gradient descent)."""

    @abstractmethod
    def key_poses(self, context: SkillContext, parameters: torch.Tensor) -> KeyPoseBatch:
        """Key poses for a batch of physical parameter vectors.

        Args:
            context: The scene quantities of this decision.
            parameters: Shape (B, P), physical units, canonical order.

        Returns:
            Shape (B, K, ...) key poses, K = ``len(self.specs)``.
        """

    def motion_goal(
        self,
        context: SkillContext,
        parameters: dict[str, float],
        names: tuple[str, ...],
        *,
        timeout_s: float,
        first: int = 0,
        stop: int | None = None,
    ) -> MotionGoal:
        """The robot goal for one parameter vector (key poses ``first`` to ``stop``).

        Args:
            context: The scene quantities of this decision.
            parameters: Physical parameters by name (validated by the caller).
            names: Canonical parameter order.
            timeout_s: Time allowed for these key poses.
            first: Index of the first key pose to include.
            stop: One past the last key pose to include (all when None).
        """
        vector = torch.tensor([[parameters[name] for name in names]], dtype=torch.float64)
        batch = self.key_poses(context, vector)
        poses = []
        for index, spec in list(enumerate(self.specs))[first:stop]:
            poses.append(
                KeyPose(
                    position_in_world_m=tuple(float(v) for v in batch.positions_in_world_m[0, index]),
                    quaternion_wxyz_in_world=tuple(
                        float(v) for v in batch.quaternions_wxyz_in_world[0, index]
                    ),
                    settings=spec,
                )
            )
        return MotionGoal(key_poses=tuple(poses), timeout_s=timeout_s)


def stack_poses(positions: list[torch.Tensor], quaternions: list[torch.Tensor]) -> KeyPoseBatch:
    """Stacks per-pose tensors (B, 3) and (B, 4) (or broadcastable) into a batch."""
    batch = max(p.shape[0] for p in positions)
    return KeyPoseBatch(
        positions_in_world_m=torch.stack([p.expand(batch, 3) for p in positions], dim=1),
        quaternions_wxyz_in_world=torch.stack([q.expand(batch, 4) for q in quaternions], dim=1),
    )
