"""The arm reached over zenoh, behind the :class:`skills.robot.Robot` interface.

:class:`ZenohRobot` turns each Robot call into one protocol command (see
:mod:`executive.backends.zenoh.protocol`): ``send_goal`` sends the goal with a fresh goal id
and returns on the driver's ack; ``poll`` asks for the goal's progress (in lockstep the
simulated driver advances one control step per poll, as the in-process simulator does);
``state`` reads the arm. Nothing blocks longer than the call's timeout.

Lockstep (``cache_reads``): the simulated arm moves only inside this executive's own
commands, so the state a command's reply carries, or one ``state`` read, stays exact until the
next command that may change the driver (:attr:`DriverClient.generation`); ``state`` then
answers from it instead of asking again (the tree reads the state several times a tick).

A lost driver (no reply, its liveliness token gone) never hangs the tree and never raises
out of ``state``: the robot reports a fault ``robot driver lost: ...`` naming the endpoint,
so the tree's robot-fault guard stops the run; ``poll`` fails the goal with that reason,
``send_goal`` raises it; ``cancel`` and ``stop`` have nothing left to stop and return.
"""

from __future__ import annotations

import logging
from dataclasses import replace

from executive.backends.zenoh.protocol import (
    CancelRequest,
    ClearFaultRequest,
    PollRequest,
    SendGoalRequest,
    StateRequest,
    StopRequest,
    goal_to_message,
    robot_state_from_message,
    status_from_message,
)
from executive.backends.zenoh.transport import DriverClient, DriverError, DriverLostError
from skills.robot import FaultKind, GoalState, GoalStatus, MotionGoal, PostureGoal, RobotState

log = logging.getLogger(__name__)


class ZenohRobot:
    """The driver's arm (a :class:`skills.robot.Robot`).

    Args:
        client: The session with the driver.
        home_posture_rad: The arm's home posture, as the driver reported it.
        state: The arm's last reported state.
        cache_reads: The driver's clock is lockstep (see the module docstring).
    """

    def __init__(
        self,
        client: DriverClient,
        home_posture_rad: tuple[float, ...],
        state: RobotState,
        *,
        cache_reads: bool = False,
    ):
        self._client = client
        self._home_posture_rad = tuple(home_posture_rad)
        self._cache_reads = cache_reads
        self._remember(state)
        self._goal_id: str | None = None
        self._last_status: GoalStatus | None = None

    @property
    def home_posture_rad(self) -> tuple[float, ...]:
        return self._home_posture_rad

    def send_goal(self, goal: MotionGoal | PostureGoal) -> str:
        """Starts ``goal``; returns its id once the driver has acknowledged it.

        Raises:
            RuntimeError: The driver refused it (a goal is running, a fault), or is lost.
        """
        goal_id = self._client.next_goal_id()
        message = goal_to_message(goal)
        ack = self._client.call("send_goal", SendGoalRequest(protocol=1, goal_id=goal_id, goal=message))
        if ack.goal_id != goal_id:
            raise DriverError("send_goal", "internal", f"acknowledged goal {ack.goal_id!r}, not {goal_id!r}")
        self._goal_id = ack.goal_id
        self._last_status = GoalStatus(
            goal_id=ack.goal_id, state=GoalState.RUNNING, key_pose_index=0, elapsed_s=0.0
        )
        return ack.goal_id

    def poll(self) -> GoalStatus:
        """The goal's progress; FAILED with the reason once the driver is lost."""
        if self._goal_id is None or self._last_status is None:
            raise RuntimeError("no goal has been sent")
        if self._last_status.state is not GoalState.RUNNING and self._client.lost is not None:
            return self._last_status
        try:
            result = self._client.call("poll", PollRequest(protocol=1, goal_id=self._goal_id))
        except DriverLostError as error:
            self._last_status = replace(self._last_status, state=GoalState.FAILED, reason=str(error))
            return self._last_status
        self._last_status = status_from_message(result.status)
        self._remember(robot_state_from_message(result.robot))
        return self._last_status

    def cancel(self) -> None:
        """Ends the current goal as CANCELED (nothing to do once the driver is lost)."""
        try:
            result = self._client.call("cancel", CancelRequest(protocol=1))
        except DriverLostError:
            return
        if result.status is not None and result.status.goal_id == self._goal_id:
            self._last_status = status_from_message(result.status)
        self._remember(robot_state_from_message(result.robot))

    def stop(self) -> None:
        """Stops all motion at once (nothing to do once the driver is lost)."""
        try:
            result = self._client.call("stop", StopRequest(protocol=1))
        except DriverLostError:
            return
        self._remember(robot_state_from_message(result.robot))
        if self._last_status is not None and self._last_status.state is GoalState.RUNNING:
            self._last_status = replace(self._last_status, state=GoalState.CANCELED, reason="canceled")

    def clear_fault(self) -> None:
        """Acknowledges a fault on the arm (a lost driver stays lost)."""
        try:
            result = self._client.call("clear_fault", ClearFaultRequest(protocol=1))
        except DriverLostError:
            return
        self._remember(robot_state_from_message(result.robot))

    def state(self) -> RobotState:
        """The arm's state; once the driver is lost, its last state with the loss as the fault."""
        lost = self._client.lost
        if lost is not None:
            return replace(self._last_state, fault=lost, fault_kind=FaultKind.OFFLINE.value)
        if self._cache_reads and self._state_generation == self._client.generation:
            return self._last_state
        try:
            result = self._client.call("state", StateRequest(protocol=1))
        except DriverLostError as error:
            return replace(self._last_state, fault=str(error), fault_kind=FaultKind.OFFLINE.value)
        self._remember(robot_state_from_message(result.robot))
        return self._last_state

    def _remember(self, state: RobotState) -> None:
        """``state`` as the arm's, read at the client's current generation."""
        self._last_state = state
        self._state_generation = self._client.generation
