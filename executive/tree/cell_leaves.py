"""Leaves around the skill attempts: attempt bookkeeping, recovery ends, guards, VerifyCell."""

from __future__ import annotations

from py_trees.common import Status

from executive.tree import keys
from executive.tree.leaf import CellLeaf
from skills.robot import fault_kind_of


class BeginAttempt(CellLeaf):
    """Opens an attempt of a step: counts it and, for a fallback, records which one ran.

    Args:
        name: Node name.
        step: The configured step.
        fallback: The fallback's label (``heuristic``, ``replan``, ``sweep`` ...), or None
            for the step's own attempts.
    """

    def __init__(self, name: str, step: str, fallback: str | None = None):
        super().__init__(name, step)
        self.fallback = fallback

    def update(self) -> Status:
        """Called once when the attempt starts; bookkeeping only, never touches the robot."""
        record = self.record()
        fallbacks = record.fallbacks if self.fallback is None else (*record.fallbacks, self.fallback)
        record = self.update_record(status="running", attempts=record.attempts + 1, fallbacks=fallbacks)
        label = "attempt" if self.fallback is None else f"fallback {self.fallback}"
        self.feedback_message = f"{self.step}: {label} (attempt {record.attempts})"
        return Status.SUCCESS


class StepFailed(CellLeaf):
    """The last child of a step: retries and fallbacks are spent, the step fails cleanly."""

    def __init__(self, name: str, step: str):
        super().__init__(name, step)

    def update(self) -> Status:
        """Called once when everything else failed; marks the step failed."""
        record = self.update_record(status="failed")
        self.feedback_message = f"{self.step} failed after {record.attempts} attempt(s): {record.reason}"
        return Status.FAILURE


class StopForOperator(CellLeaf):
    """The ``operator`` fallback: stops the robot safely, asks for a person, fails the run."""

    def __init__(self, name: str, step: str):
        super().__init__(name, step, writes=(keys.OPERATOR_REQUEST,))

    def update(self) -> Status:
        """Called once; stops the arm (holding still) and fills the operator request."""
        self.services.stop_robot()
        record = self.update_record(status="failed", fallbacks=(*self.record().fallbacks, "operator"))
        request = (
            f"{self.step} failed after {record.attempts} attempt(s) and its fallbacks "
            f"({', '.join(record.fallbacks)}): {record.reason}; the robot is stopped and holding still"
        )
        self.write(keys.OPERATOR_REQUEST, request)
        self.feedback_message = request
        return Status.FAILURE


class AbortRun(CellLeaf):
    """The ``abort`` fallback: stops the robot and ends the run as failed, asking no one."""

    def __init__(self, name: str, step: str):
        super().__init__(name, step, writes=(keys.ABORT_REASON,))

    def update(self) -> Status:
        """Called once; stops the arm and records why the run was aborted."""
        self.services.stop_robot()
        record = self.update_record(status="failed", fallbacks=(*self.record().fallbacks, "abort"))
        reason = f"{self.step} failed after {record.attempts} attempt(s): {record.reason}"
        self.write(keys.ABORT_REASON, reason)
        self.feedback_message = f"aborted: {reason}"
        return Status.FAILURE


class RobotFaultGuard(CellLeaf):
    """Ticked before the task every tick: FAILURE (stopping the tree) once the robot has an
    unrecoverable fault (:class:`skills.robot.FaultKind`), or a recoverable one that is still
    set a tick after it was first seen. A recoverable fault is the running skill's to handle:
    its execution clears it within the tick it polls it and backs out
    (:mod:`skills.execution`); one nobody clears (it came while no skill ran, or the back-out
    faulted again) stops the tree like any other."""

    reticked_every_tick = True  # the run log reports it only when its status changes

    def __init__(self, name: str):
        super().__init__(name, None, writes=(keys.STOP_REASON,))
        self._recoverable_seen = False

    def update(self) -> Status:
        """Called every tick; reads the robot's state only (cheap)."""
        state = self.services.robot_state()
        fault = state.fault
        if fault is None:
            self._recoverable_seen = False
            return Status.SUCCESS
        if fault_kind_of(state.fault_kind).recoverable and not self._recoverable_seen:
            self._recoverable_seen = True  # the skill's execution gets this tick to handle it
            return Status.SUCCESS
        self.services.stop_robot()
        self.write(keys.STOP_REASON, f"robot fault: {fault}")
        self.feedback_message = f"robot fault: {fault}"
        return Status.FAILURE


class WorkspaceGuard(CellLeaf):
    """Ticked before the task every tick: FAILURE once an object has left the workspace."""

    reticked_every_tick = True  # the run log reports it only when its status changes

    def __init__(self, name: str):
        super().__init__(name, None, writes=(keys.STOP_REASON,))

    def update(self) -> Status:
        """Called every tick; checks the monitored scene's positions (cheap, never blocks)."""
        outside = self.services.objects_outside_workspace(self.services.monitor_scene())
        if not outside:
            return Status.SUCCESS
        self.services.stop_robot()
        reason = f"object(s) left the workspace: {', '.join(outside)}"
        self.write(keys.STOP_REASON, reason)
        self.feedback_message = reason
        return Status.FAILURE


class VerifyCell(CellLeaf):
    """The cell's success check (every object inside the shelf and upright), last of all."""

    def __init__(self, name: str):
        super().__init__(name, None, writes=(keys.CELL_VERDICT,))

    def update(self) -> Status:
        """Called once after the last step; perceives and judges (fast)."""
        verdict = self.services.check_cell(self.services.perceive())
        self.write(keys.CELL_VERDICT, verdict)
        failing = [v.name for v in verdict.objects if not v.success]
        self.feedback_message = (
            "success: every object inside and upright"
            if verdict.success
            else (f"failed: {', '.join(failing)} not inside or not upright")
        )
        return Status.SUCCESS if verdict.success else Status.FAILURE
