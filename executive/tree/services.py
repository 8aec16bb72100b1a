"""What the tree's leaves may ask of the cell: the one boundary tree tests replace.

:class:`TreeServices` is the protocol; :class:`executive.cell.services.CellServices`
implements it on an opened cell. Leaves call these methods from their lifecycle methods.
``plan`` is the one slow call: leaves run it in a worker thread.
"""

from __future__ import annotations

from typing import Any, Protocol

from executive.success_check import SuccessReport
from executive.tree.records import PlannedParameters, SkillRequest
from skills.execution import SkillExecution
from skills.robot import RobotState
from skills.scene import SceneState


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
