"""What every behavior primitive is: its parameters, key poses, heuristic, checks and verdict.

A primitive turns (context, parameters) into K end-effector key poses. The function is
batched and differentiable (torch): planners call :meth:`Primitive.key_poses` on a batch of
B parameter vectors; execution calls :meth:`Primitive.motion_goal`, which runs the very
same function on one vector and attaches each pose's static execution settings (gripper
command, speed, tolerance), so what is planned and what is executed cannot drift apart.

Everything else the executive needs to know about one primitive is declared on its
:class:`Primitive` subclass too (one module per primitive, registered in
:mod:`skills.registry`): the hard limits of its parameters, the heuristic baseline's rule,
what it measures on the scenes before and after it and how that is judged, the text of its
verify node, how a demonstration's keyframe maps onto its goal, and which skills must run
before it when collecting dynamics data.

Gripper orientations are built from ``DOWN``: the grip site's z axis pointing down, its x
axis (the fingers' closing axis) along world +y.
"""

from __future__ import annotations

import functools
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, Literal

if TYPE_CHECKING:
    import torch

from skills.context import SkillContext
from skills.geometry.batched_rotations import (
    quaternion_about_axis,
    quaternion_from_matrix_constant,
    quaternion_multiply,
)
from skills.parameter_spaces import ParameterSpec
from skills.robot import GripperCommand, KeyPose, KeyPoseSettings, MotionGoal
from skills.scene import SceneState


@functools.cache
def down_wxyz() -> torch.Tensor:
    """Gripper pointing down, fingers closing along world y (the arm's home orientation), (4,).

    NB: functions, not module constants, so that importing a primitive (the CLI, the cell
    schema) does not import torch; each is computed once.
    """
    return quaternion_from_matrix_constant([[0, 1, 0], [1, 0, 0], [0, 0, -1]])


@functools.cache
def down_fingers_along_x_wxyz() -> torch.Tensor:
    """Gripper pointing down, fingers closing along world x, (4,)."""
    import torch

    return quaternion_multiply(
        quaternion_about_axis("z", torch.tensor(torch.pi / 2, dtype=torch.float64)), down_wxyz()
    )


def via(label: str, gripper: GripperCommand, **settings: float | bool) -> KeyPoseSettings:
    """A via point: loose tolerance, no need to come to rest."""
    return KeyPoseSettings(label, gripper, tolerance_m=0.02, tolerance_rad=0.1, must_rest=False, **settings)


def press(
    label: str,
    gripper: GripperCommand,
    *,
    max_speed_m_s: float,
    gain: float,
    timeout_s: float,
    cross_gain: float | None = None,
    rotation_gain: float = 1.0,
) -> KeyPoseSettings:
    """A slow contact segment that presses on (gain > 1) and may stop short of its pose
    (``cross_gain``, ``rotation_gain``: :class:`~skills.robot.KeyPoseSettings`)."""
    return KeyPoseSettings(
        label,
        gripper,
        max_speed_m_s=max_speed_m_s,
        timeout_s=timeout_s,
        required=False,
        gain=gain,
        cross_gain=cross_gain,
        rotation_gain=rotation_gain,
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


@dataclass(frozen=True)
class PrimitiveLimits:
    """The cell's thresholds that a primitive's checks and verdict read.

    Attributes:
        max_tilt_deg: Largest tilt from upright an object may end with (``success.max_tilt_deg``).
        in_shelf_margin_m: How far an object's corners may protrude from the shelf and still
            count as inside (``success.in_shelf_margin_m``).
        table_edge_y_m: World y of the table edge the item lies at.
    """

    max_tilt_deg: float
    in_shelf_margin_m: float
    table_edge_y_m: float


ItemGoal = Literal["keep", "shift", "place"]
ITEM_GOALS: tuple[str, ...] = ("keep", "shift", "place")


class Primitive(ABC):
    """A behavior primitive.

    Subclasses define ``name``, ``specs``, ``parameters``, ``verify_label``,
    :meth:`key_poses`, :meth:`heuristic_values`, :meth:`checks` and :meth:`verify`, and
    set the goal-mapping traits and ``collection_prerequisites`` where the defaults do not fit.
    """

    name: ClassVar[str]
    """The skill's name in cell files, on the command line and in reports."""
    specs: ClassVar[tuple[KeyPoseSettings, ...]]
    """Static execution settings of each key pose (K of them), in order."""
    parameters: ClassVar[tuple[ParameterSpec, ...]]
    """The parameters in canonical order, with the hard limits any cell's bounds must lie in."""
    verify_label: ClassVar[str]
    """What its verify node checks, in the node's name; ``{tilt}`` becomes the cell's
    ``success.max_tilt_deg``."""
    keeps_shelf_objects: ClassVar[bool] = False
    """Goal mapping: every shelf object's goal is its current pose (the skill must not move
    them). False: the shelf objects get the demonstration's poses, matched by rank."""
    item_goal: ClassVar[ItemGoal] = "keep"
    """Goal mapping of the item: ``keep`` its current pose, ``shift`` it by the
    demonstration item's displacement during the skill (the same overhang past the table
    edge), or ``place`` it into the shelf's free space at the demonstration's gap from the
    stack."""
    item_must_end_inside: ClassVar[bool] = False
    """Planning: the item's goal particles must lie inside the shelf."""
    stands_shelf_objects_up: ClassVar[bool] = False
    """The skill is what leaves the shelf objects upright: a demonstration that includes it
    must pass the whole cell success check, one without it only the item's part."""
    collection_prerequisites: ClassVar[tuple[str, ...]] = ()
    """Skills that run (heuristic parameters, unrecorded) before this one in each episode of
    ``executive collect``; each must succeed and pass its verification."""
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

    @abstractmethod
    def heuristic_values(self, context: SkillContext) -> dict[str, float]:
        """The heuristic baseline's parameters for ``context``, before clipping.

        :func:`skills.heuristics.heuristic_parameters` clips them into a cell's bounds.

        Returns:
            Physical value of every parameter by name.
        """

    def scene_limits(self, context: SkillContext) -> dict[str, tuple[float, float]]:
        """The scene's limits on the parameters: (low, high) by name, physical units, for the
        parameters whose feasible values depend on the walls, the free space or the gripper's
        size (:func:`skills.feasibility.scene_space` intersects them with the cell's bounds).
        ``low > high`` means that no value fits. Default: no limits."""
        return {}

    @abstractmethod
    def checks(self, before: SceneState, after: SceneState, limits: PrimitiveLimits) -> dict[str, Any]:
        """What the skill was for, measured on the scenes before and after it.

        Returns:
            JSON-ready measurements and flags (they go into reports as they are).
        """

    @abstractmethod
    def verify(self, checks: dict[str, Any], limits: PrimitiveLimits) -> tuple[bool, str]:
        """The verdict on :meth:`checks`' measurements.

        Returns:
            (whether the skill did what it was for, one line saying what was measured).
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
        import torch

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
    import torch

    batch = max(p.shape[0] for p in positions)
    return KeyPoseBatch(
        positions_in_world_m=torch.stack([p.expand(batch, 3) for p in positions], dim=1),
        quaternions_wxyz_in_world=torch.stack([q.expand(batch, 4) for q in quaternions], dim=1),
    )
