"""What the tree's leaves may ask of the cell: the one boundary tree tests replace.

:class:`TreeServices` is the protocol; :class:`CellServices` implements it on a cell's
robot and scene source (the simulated cell today, a zenoh robot with vision later) with the
cell's skills and, for planned runs, its :class:`~executive.skill_planning.SkillPlanner`.
Nothing here knows the tree; leaves call these methods from their lifecycle methods.
``plan`` is the one slow call: leaves run it in a worker thread.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, Protocol

from executive.config.loading import LoadedCell
from executive.skill_runner import PRIMITIVES, CellSkills
from executive.success_check import SuccessReport, check_success
from executive.tree.records import PlannedParameters, SkillRequest
from skills.execution import SkillExecution
from skills.heuristics import heuristic_parameters
from skills.parameter_spaces import ParameterSpace
from skills.robot import Robot, RobotState
from skills.scene import SceneState

WORKSPACE_MARGIN_XY_M = 0.30  # an object this far beyond the table's edges has left the workspace (the
# item overhangs the +y edge and is carried beyond it during transport)
WORKSPACE_BELOW_TABLE_M = 0.05  # ... or this far below the table top (it fell)
WORKSPACE_ABOVE_TABLE_M = 0.80  # ... or this far above it


class TreeServices(Protocol):
    """The cell as the tree's leaves see it."""

    seed: int  # the run's scene seed (plans derive their seeds from it)

    def perceive(self) -> SceneState:
        """The current scene from the configured source (ground truth or vision)."""
        ...

    def monitor_scene(self) -> SceneState:
        """The scene the every-tick guards watch: cheap, never raises for a lost object
        (in sim the simulator's state; on a real cell a safety monitor or the last perceived
        scene)."""
        ...

    def heuristic(self, request: SkillRequest, scene: SceneState) -> PlannedParameters:
        """Heuristic parameters of ``request.skill`` for ``scene`` (fast)."""
        ...

    def plan(self, request: SkillRequest, scene: SceneState, seed: int) -> PlannedParameters:
        """Plans ``request`` from ``scene``. Slow and blocking: call it from a worker thread."""
        ...

    def execution(self, request: SkillRequest, parameters: dict[str, float]) -> SkillExecution:
        """A not yet started execution (``start`` / ``tick`` / ``cancel``) on the robot.

        Raises:
            skills.parameter_spaces.ParameterError: Parameters outside ``request.bounds``.
        """
        ...

    def checks(self, skill: str, before: SceneState, after: SceneState) -> dict[str, Any]:
        """The skill's measurements on the scenes before and after it."""
        ...

    def achieved_error_mm(self, planned: PlannedParameters, after: SceneState) -> float | None:
        """RMS distance (mm) of the planned-for objects to their goal; None for heuristics."""
        ...

    def check_cell(self, scene: SceneState) -> SuccessReport:
        """The cell's success check."""
        ...

    def robot_state(self) -> RobotState:
        """The arm's state (its clock and any fault)."""
        ...

    def stop_robot(self) -> None:
        """Stops all motion at once and holds still."""
        ...

    def objects_outside_workspace(self, scene: SceneState) -> list[str]:
        """Names of the objects that left the workspace (fell off the table, flew away)."""
        ...


class CellServices:
    """:class:`TreeServices` on a cell's robot and scene source.

    Args:
        cell: The validated cell.
        robot: The arm.
        perceive: Returns the current scene.
        monitor: Returns the scene the guards watch (``perceive`` when None).
        planner: The cell's :class:`~executive.skill_planning.SkillPlanner`; None for
            heuristic runs (``plan`` then raises).
        seed: The run's scene seed.
        budget_scale: Multiplies every plan's samples (tests use small budgets).
    """

    def __init__(
        self,
        cell: LoadedCell,
        robot: Robot,
        perceive: Callable[[], SceneState],
        *,
        monitor: Callable[[], SceneState] | None = None,
        planner: Any = None,
        seed: int = 0,
        budget_scale: float = 1.0,
    ):
        self.cell = cell
        self.seed = seed
        self.robot = robot
        self._perceive = perceive
        self._monitor = monitor or perceive
        self.skills = CellSkills(cell, robot, perceive)
        self.planner = planner
        self.budget_scale = budget_scale

    def perceive(self) -> SceneState:
        return self._perceive()

    def monitor_scene(self) -> SceneState:
        return self._monitor()

    def heuristic(self, request: SkillRequest, scene: SceneState) -> PlannedParameters:
        space = ParameterSpace.from_bounds(request.skill, request.bounds_dict())
        parameters = heuristic_parameters(request.skill, self.skills.context(scene), space)
        return PlannedParameters(skill=request.skill, source="heuristic", parameters=parameters)

    def plan(self, request: SkillRequest, scene: SceneState, seed: int) -> PlannedParameters:
        from models.planning.optimisers import Budget
        from models.planning.planner import plan

        if self.planner is None:
            raise RuntimeError("this run has no planner (heuristic mode)")
        parts = self.planner.problem(request.skill, scene)
        space = ParameterSpace.from_bounds(request.skill, request.bounds_dict())
        problem = dataclasses.replace(parts.problem, space=space)
        parts = dataclasses.replace(parts, problem=problem)
        budget = Budget(
            samples=max(1, int(request.budget.samples * self.budget_scale)),
            iterations=request.budget.iterations,
            time_limit_s=request.budget.time_limit_s,
        )
        prior = self.planner.prior(parts, settings=request.budget)
        result = plan(
            self.planner.models[request.skill],
            problem,
            optimiser=request.budget.optimizer,
            budget=budget,
            seed=seed,
            prior=prior,
            second_opinion=self.planner.second_opinion(parts, scene, settings=request.budget),
            pool=self.planner.pool,
        )
        return PlannedParameters(
            skill=request.skill,
            source="planner",
            parameters=result.parameters,
            cost=float(result.cost),
            predicted_error_mm=float(result.predicted_error_mm),
            plan_time_s=float(result.plan_time_s),
            evaluated=int(result.evaluated),
            optimizer=result.optimiser,
            kept_prior=result.kept_prior if prior is not None else None,
            vetoed=result.vetoed if prior is not None else None,
            problem=parts,
        )

    def execution(self, request: SkillRequest, parameters: dict[str, float]) -> SkillExecution:
        return SkillExecution(
            self.robot,
            PRIMITIVES[request.skill],
            ParameterSpace.from_bounds(request.skill, request.bounds_dict()),
            parameters,
            perceive=self._perceive,
            context_of=self.skills.context,
            timeout_s=request.max_duration_s,
        )

    def checks(self, skill: str, before: SceneState, after: SceneState) -> dict[str, Any]:
        return self.skills.checks(skill, before, after)

    def achieved_error_mm(self, planned: PlannedParameters, after: SceneState) -> float | None:
        if planned.problem is None or self.planner is None:
            return None
        return float(self.planner.achieved_error_mm(planned.problem, after))

    def check_cell(self, scene: SceneState) -> SuccessReport:
        success = self.cell.config.success
        return check_success(
            scene, max_tilt_deg=success.max_tilt_deg, in_shelf_margin_m=success.in_shelf_margin_m
        )

    def robot_state(self) -> RobotState:
        return self.robot.state()

    def stop_robot(self) -> None:
        self.robot.stop()

    def objects_outside_workspace(self, scene: SceneState) -> list[str]:
        table = self.cell.config.table
        centre_x, centre_y = table.center_xy_in_world_m
        half_x = table.size_m[0] / 2 + WORKSPACE_MARGIN_XY_M
        half_y = table.size_m[1] / 2 + WORKSPACE_MARGIN_XY_M
        low_z = table.top_height_m - WORKSPACE_BELOW_TABLE_M
        high_z = table.top_height_m + WORKSPACE_ABOVE_TABLE_M
        outside = []
        for obj in scene.objects:
            x, y, z = obj.position_in_world_m
            if abs(x - centre_x) > half_x or abs(y - centre_y) > half_y or not low_z <= z <= high_z:
                outside.append(obj.name)
        return outside
