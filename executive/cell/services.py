"""The tree's services on an opened cell: :class:`CellServices`.

It implements :class:`executive.tree.services.TreeServices` on a cell's robot and scene
source (whatever backend :func:`executive.cell.open.open_cell` chose) with the cell's skills
and, for planned runs, its :class:`~executive.cell.planning.SkillPlanner`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from executive.cell.known_masses import with_recorded_masses
from executive.cell.skills import CellSkills
from executive.config.loading import LoadedCell
from executive.success_check import SuccessReport, check_success
from executive.tree.records import PlannedParameters, SkillRequest
from models.planning.costs import predicted_verdict
from skills.execution import SkillExecution
from skills.heuristics import heuristic_parameters
from skills.parameter_spaces import ParameterSpace
from skills.registry import primitive
from skills.robot import Robot, RobotState
from skills.scene import SceneState

WORKSPACE_MARGIN_XY_M = 0.30  # an object this far beyond the table's edges has left the workspace (the
# item overhangs the +y edge and is carried beyond it during transport)
WORKSPACE_BELOW_TABLE_M = 0.05  # ... or this far below the table top (it fell)
WORKSPACE_ABOVE_TABLE_M = 0.80  # ... or this far above it


class CellServices:
    """:class:`~executive.tree.services.TreeServices` on a cell's robot and scene source.

    Args:
        cell: The validated cell.
        robot: The arm.
        perceive: Returns the current scene.
        monitor: Returns the scene the guards watch (``perceive`` when None).
        planner: The cell's :class:`~executive.cell.planning.SkillPlanner`; None for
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
        if self.planner is None:
            raise RuntimeError("this run has no planner (heuristic mode)")
        told = with_recorded_masses(scene, self.seed, self.cell.config.model.mass_error_fraction)
        result, parts = self.planner.plan(
            request.skill,
            told,
            scale=self.budget_scale,
            seed=seed,
            settings=request.budget,
            space=ParameterSpace.from_bounds(request.skill, request.bounds_dict()),
        )
        with_prior = request.budget.prior != "none"
        worst_tilt_deg, predicted_success = predicted_verdict(result.predicted_particles, parts.problem)
        return PlannedParameters(
            skill=request.skill,
            source="planner",
            parameters=result.parameters,
            cost=float(result.cost),
            predicted_error_mm=float(result.predicted_error_mm),
            plan_time_s=float(result.plan_time_s),
            evaluated=int(result.evaluated),
            optimizer=result.optimiser,
            kept_prior=result.kept_prior if with_prior else None,
            vetoed=result.vetoed if with_prior else None,
            predicted_worst_tilt_deg=worst_tilt_deg,
            predicted_success=predicted_success,
            ensemble_size=result.ensemble_size,
            problem=parts,
        )

    def execution(self, request: SkillRequest, parameters: dict[str, float]) -> SkillExecution:
        return SkillExecution(
            self.robot,
            primitive(request.skill),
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
