"""Running primitives in a cell: parameters, heuristics, execution and per-skill checks.

:class:`CellSkills` binds a cell's config to a robot and a scene source (the simulated cell
here; a zenoh robot and vision later). It owns the cell's parameter spaces, builds each
decision's :class:`~skills.context.SkillContext` from the perceived scene, runs a primitive
to the end and measures what the primitive was for (``Primitive.checks``, e.g. the shelf
objects' tilt for sweep, the item's overhang for push, the item released inside the shelf
and upright for transport) against the cell's thresholds (``CellConfig.primitive_limits``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

from executive.config.loading import LoadedCell
from skills.context import SkillContext, context_from_scene
from skills.execution import ExecutionState, SkillExecution
from skills.heuristics import heuristic_parameters
from skills.parameter_spaces import ParameterSpace
from skills.registry import primitive
from skills.robot import KeyPose, Robot
from skills.scene import SceneState, lean_sign_of


@dataclass
class StepOutcome:
    """One executed primitive.

    Attributes:
        skill: Its name.
        parameters: Physical parameters it ran with.
        state: How the execution ended.
        reason: Why it failed, if it did.
        key_poses: The key poses sent to the robot.
        reached: (label, robot time) of each key pose reached.
        robot_time_s: Robot (simulated) time it took.
        wall_time_s: Wall time it took.
        before: The scene before.
        after: The scene after.
        checks: The skill's own measurements (see :meth:`CellSkills.checks`).
    """

    skill: str
    parameters: dict[str, float]
    state: ExecutionState
    reason: str | None
    key_poses: list[KeyPose]
    reached: list[tuple[str, float]]
    robot_time_s: float
    wall_time_s: float
    before: SceneState
    after: SceneState
    checks: dict[str, Any] = field(default_factory=dict)


class CellSkills:
    """The primitives of one cell, bound to a robot and a scene source.

    Args:
        cell: The validated cell.
        robot: The arm.
        perceive: Returns the current scene.
    """

    def __init__(self, cell: LoadedCell, robot: Robot, perceive):
        self.cell = cell
        self.robot = robot
        self.perceive = perceive
        config = cell.config
        self.steps = {step.skill: step for step in config.skills}
        self.limits = config.primitive_limits()
        self.table_edge_y_m = self.limits.table_edge_y_m
        self.lean_sign: float | None = None  # the side the objects lean on, decided once per run

    def space(self, skill: str) -> ParameterSpace:
        """The skill's parameter space in this cell."""
        if skill not in self.steps:
            raise KeyError(f"skill {skill!r} is not a step of cell {self.cell.config.cell_id!r}")
        return ParameterSpace.from_bounds(skill, self.steps[skill].bounds)

    def context(self, scene: SceneState) -> SkillContext:
        """The decision context of ``scene``. The side the objects lean on is decided once per
        run, from the first scene (:func:`skills.scene.lean_sign_of`), and kept: the walls do
        not move, and a sweep pushes the objects towards the lean wall, so the free side only
        grows. Re-read after a failed attempt, it flipped in 8 of the generalisation suite's 60
        cells, and every such run then started its next sweep in the narrow gap by the lean wall."""
        if self.lean_sign is None:
            self.lean_sign = lean_sign_of(scene)
        return context_from_scene(
            scene,
            table_top_m=self.cell.config.table.top_height_m,
            table_edge_y_m=self.table_edge_y_m,
            lean_sign=self.lean_sign,
        )

    def heuristic(self, skill: str) -> dict[str, float]:
        """Heuristic parameters of ``skill`` for the current scene."""
        return heuristic_parameters(skill, self.context(self.perceive()), self.space(skill))

    def execution(self, skill: str, parameters: dict[str, float], *, settle: bool = True) -> SkillExecution:
        """A not yet started execution of ``skill`` (for callers that tick it themselves).

        ``settle=False`` ends it at the last key pose instead of when the scene is at rest.
        """
        return SkillExecution(
            self.robot,
            primitive(skill),
            self.space(skill),
            parameters,
            perceive=self.perceive,
            context_of=self.context,
            timeout_s=self.steps[skill].max_duration_s,
            settle=settle,
        )

    def execute(self, skill: str, parameters: dict[str, float], *, settle: bool = True) -> StepOutcome:
        """Runs ``skill`` to the end (blocking) and measures its outcome (``settle``: see
        :meth:`execution`).

        Raises:
            skills.parameter_spaces.ParameterError: Bad parameters (before the robot moves).
        """
        execution = self.execution(skill, parameters, settle=settle)
        before = self.perceive()
        started = time.perf_counter()
        state = execution.run_to_end()
        wall_s = time.perf_counter() - started
        after = self.perceive()
        outcome = StepOutcome(
            skill=skill,
            parameters=execution.parameters,
            state=state,
            reason=execution.record.reason,
            key_poses=list(execution.record.key_poses),
            reached=list(execution.record.reached),
            robot_time_s=execution.record.duration_s,
            wall_time_s=wall_s,
            before=before,
            after=after,
        )
        outcome.checks = self.checks(skill, before, after)
        if execution.record.hang_length_m is not None:
            outcome.checks["hang_length_m"] = round(execution.record.hang_length_m, 4)
        return outcome

    def checks(self, skill: str, before: SceneState, after: SceneState) -> dict[str, Any]:
        """What the skill was for, measured on the scenes before and after it
        (``Primitive.checks`` against the cell's thresholds, e.g. sweep: whether every shelf
        object now stands within ``max_tilt_deg`` and inside the shelf; push: whether the
        item overhangs the table edge enough to grasp; transport: the item inside the shelf,
        upright, and let go)."""
        return primitive(skill).checks(before, after, self.limits)
