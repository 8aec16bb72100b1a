"""Running primitives in a cell: parameters, heuristics, execution and per-skill checks.

:class:`CellSkills` binds a cell's config to a robot and a scene source (the simulated cell
here; a zenoh robot and vision later). It owns the cell's parameter spaces, builds each
decision's :class:`~skills.context.SkillContext` from the perceived scene, runs a primitive
to the end and measures what the primitive was for: the shelf objects' tilt for sweep, the
item's overhang for push, the item released inside the shelf and upright for transport.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from executive.config.loading import LoadedCell
from skills.context import REQUIRED_OVERHANG_M, SkillContext, context_from_scene
from skills.execution import ExecutionState, SkillExecution
from skills.heuristics import heuristic_parameters
from skills.parameter_spaces import ParameterSpace
from skills.primitive import Primitive
from skills.push import Push
from skills.robot import KeyPose, Robot
from skills.scene import SceneState
from skills.sweep import Sweep
from skills.transport import Transport

PRIMITIVES: dict[str, Primitive] = {"sweep": Sweep(), "push": Push(), "transport": Transport()}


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


def mean_shelf_tilt_deg(scene: SceneState) -> float:
    """Mean tilt of the shelf objects (deg)."""
    tilts = [obj.tilt_deg() for obj in scene.objects if obj.role == "shelf"]
    return float(np.mean(tilts)) if tilts else 0.0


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
        self.table_edge_y_m = config.table.center_xy_in_world_m[1] + config.table.size_m[1] / 2

    def space(self, skill: str) -> ParameterSpace:
        """The skill's parameter space in this cell."""
        if skill not in self.steps:
            raise KeyError(f"skill {skill!r} is not a step of cell {self.cell.config.cell_id!r}")
        return ParameterSpace.from_bounds(skill, self.steps[skill].bounds)

    def context(self, scene: SceneState) -> SkillContext:
        """The decision context of ``scene``."""
        return context_from_scene(
            scene, table_top_m=self.cell.config.table.top_height_m, table_edge_y_m=self.table_edge_y_m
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
            PRIMITIVES[skill],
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
        """What the skill was for, measured on the scenes before and after it.

        sweep: mean shelf-object tilt before and after, the worst after, and whether every
        shelf object now stands within the cell's ``max_tilt_deg`` and inside the shelf
        (``shelf_upright``, the cell success check's part for the shelf objects); push: the item's overhang past the
        table edge and whether it reaches the grasp's need; transport: the item inside the
        shelf, upright, and let go (not between the fingers).
        """
        success = self.cell.config.success
        if skill == "sweep":
            tilt_before, tilt_after = mean_shelf_tilt_deg(before), mean_shelf_tilt_deg(after)
            shelf_objects = [obj for obj in after.objects if obj.role == "shelf"]
            leaning = [obj.name for obj in shelf_objects if obj.tilt_deg() > success.max_tilt_deg]
            outside = [
                obj.name
                for obj in shelf_objects
                if after.shelf.protrusion_m(obj.corners_in_world_m()) > success.in_shelf_margin_m
            ]
            return {
                "mean_tilt_before_deg": round(tilt_before, 2),
                "mean_tilt_after_deg": round(tilt_after, 2),
                "worst_tilt_deg": round(max((obj.tilt_deg() for obj in shelf_objects), default=0.0), 2),
                "reduced_tilt": tilt_after < tilt_before,
                "leaning": leaning,
                "outside": outside,
                "shelf_upright": not leaning and not outside,
            }
        item = after.object("item")
        if skill == "push":
            overhang = self.item_overhang_m(after)
            return {
                "overhang_m": round(overhang, 4),
                "required_overhang_m": REQUIRED_OVERHANG_M,
                "graspable": overhang >= REQUIRED_OVERHANG_M,
            }
        protrusion = after.shelf.protrusion_m(item.corners_in_world_m())
        gripper = after.gripper
        released = gripper is None or gripper.fingerpad_distance_m > item.size_m[2] + 0.01
        return {
            "item_in_shelf": protrusion <= success.in_shelf_margin_m,
            "item_tilt_deg": round(item.tilt_deg(), 2),
            "item_upright": item.tilt_deg() <= success.max_tilt_deg,
            "released": released,
            "stowed": protrusion <= success.in_shelf_margin_m
            and item.tilt_deg() <= success.max_tilt_deg
            and released,
        }

    def item_overhang_m(self, scene: SceneState) -> float:
        """How far the item's furthest point lies past the table edge (negative: inside)."""
        corners = scene.object("item").corners_in_world_m()
        return float(corners[:, 1].max() - self.table_edge_y_m)
