"""The real arm behind the :class:`skills.robot.Robot` interface: a Gen3 through the Kortex API.

:class:`KortexRobot` runs the executive's goals on a
:class:`~executive.backends.kortex.connection.KortexConnection` with the key-pose semantics
of the simulated arm (:class:`executive.backends.sim.robot.SimRobot`), judged on the robot's
clock (wall time on a real arm: an injectable clock, ``time.monotonic`` by default).

Motion goals. The key poses are converted to the base frame
(:class:`~executive.backends.kortex.frames.BaseFrame`) and run as validated Cartesian
waypoint trajectories (``ValidateWaypointList``, then ``ExecuteWaypointTrajectory``): a goal
is one trajectory, split after every key pose where the arm must stop before the next one
moves (:func:`trajectory_segments`): a pose that must rest (``must_rest``), one that waits
for the fingers (``wait_for_gripper``), one after which the gripper command changes. Kortex
runs a trajectory through its waypoints on its own; a stop, or a gripper command sent when a
pose is reached, needs the trajectory to end there. Inside a trajectory, via points
(``must_rest=False``) are blended: radius ``tolerance_m`` (so the path passes within the
pose's tolerance), at most half the distance to either neighbour (Kortex refuses
overlapping blends), 0 at a trajectory's first and last waypoint (Kortex requires it of the
last; Kinova's examples keep the first). Each waypoint's maximum linear velocity is its
pose's ``max_speed_m_s``; the angular limit is the simulator's orientation setpoint speed.
A key pose within 1 mm and 0.5 deg of the previous target (the arm's pose, for the first) is
left out of the trajectory (Kortex's validation refuses a motion that goes nowhere;
``hold_goal``'s dwell moves nothing); a trajectory of such poses only is not sent.

A key pose counts as reached when the measured grip site is within ``tolerance_m`` and
``tolerance_rad`` of it (a zero tolerance is never reached: ``hold_goal``'s dwell); a pose
that ends a trajectory also only once Kortex says the trajectory ended (``ACTION_END``), one
that must rest once the tool moves slower than :data:`REST_SPEED_M_S`, one that waits for
the gripper once the fingers have not moved for :data:`FINGER_REST_S`. A via point the
feedback never caught within tolerance counts as reached when its trajectory ends (Kortex
drove through it). The gripper command of a key pose is sent when the pose becomes the one
approached (at the goal's start, or when the previous pose is reached): the command is
"held from this key pose on", as in the simulator. A pose not reached within its
``timeout_s`` fails the goal where it is ``required``; otherwise the goal moves on: a
trajectory still driving at it is stopped (``Stop``) and the rest of its poses run from
where the arm is (a push stopped by the object it pushes). The goal's ``timeout_s`` fails
it too. ``gain``, ``cross_gain`` and ``rotation_gain`` have no Kortex counterpart (a
position-controlled trajectory does not press on) and are ignored.

Posture goals: one ``ExecuteAction`` with ``reach_joint_angles``; reached once the action
ended with every joint within ``tolerance_rad``.

Faults: an action abort the driver did not cause with its own ``Stop``, an arm reporting
``ARMSTATE_IN_FAULT`` or fault flags, or a failed Kortex call latches :attr:`RobotState.fault`
and fails the running goal with that reason. ``clear_fault`` sends ``ClearFaults`` and
unlatches it. ``cancel`` and ``stop`` send ``Stop``; :meth:`KortexRobot.emergency_stop`
sends ``ApplyEmergencyStop``. A new trajectory or action starts only once the last one
ended or aborted (after the driver's ``Stop``, :data:`STOP_WAIT_S` at most).

Polling: ``poll()`` never waits for the arm. It reads one ``RefreshFeedback``, takes the
action notifications queued since the last poll, and makes only short requests (a
validation and an execution, a gripper command, a ``Stop``); ``state()`` reuses feedback
younger than :data:`FEEDBACK_MAX_AGE_S`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from executive.backends.kortex.connection import (
    ActionEvent,
    ArmFeedback,
    CartesianWaypoint,
    KortexConnection,
    KortexError,
    KortexPose,
    TrajectoryProblem,
)
from executive.backends.kortex.frames import BaseFrame, tool_frame_problem
from skills.robot import (
    FaultKind,
    GoalState,
    GoalStatus,
    GripperCommand,
    KeyPose,
    MotionGoal,
    PostureGoal,
    RobotState,
)

# The simulated arm's home posture (robosuite Kinova3's), where every primitive starts.
GEN3_HOME_POSTURE_RAD = (0.0, 0.65, 0.0, 1.89, 0.0, 0.6, -math.pi / 2)
REST_SPEED_M_S = 0.02  # the tool counts as at rest below this speed (the simulator's threshold)
# Every waypoint's angular speed limit: the simulator's orientation setpoint speed, 1.2 rad/s.
MAX_ANGULAR_SPEED_DEG_S = math.degrees(1.2)
FINGER_REST_S = 0.15  # fingers unmoved this long count as stopped (the simulator: 3 steps at 20 Hz)
FINGER_MOVING_PERCENT = 0.5  # a gripper position change above this (% of the stroke) is motion
NO_MOTION_M = 0.001  # a key pose this close to the previous target is left out of the trajectory ...
NO_MOTION_DEG = 0.5  # ... if also turned less than this
STOP_WAIT_S = 0.5  # after the driver's own Stop: wait this long at most for Kortex's abort before moving on
CLEAR_FAULT_GRACE_S = 0.5  # after ClearFaults, the arm's fault state is not re-read for this long
FEEDBACK_MAX_AGE_S = 0.01  # state() reads the arm again when its last feedback is older than this
ROBOTIQ_STROKE_M = 0.085  # the Robotiq 2F-85's opening between the pads, fully open
# The pad centres' distance minus the opening between the pads (the simulator reads 0.110 m open).
FINGERPAD_CENTRES_BEYOND_GAP_M = 0.025
GRIPPER_POSITION = {GripperCommand.OPEN: 0.0, GripperCommand.CLOSE: 1.0}  # Kortex GRIPPER_POSITION values
MOTION_ACTIONS = ("EXECUTE_WAYPOINT_LIST", "REACH_JOINT_ANGLES")  # the action types the driver starts


def _wrap_rad(angle_rad: float) -> float:
    return (angle_rad + math.pi) % (2 * math.pi) - math.pi


def _angle_between_rad(first_wxyz, second_wxyz) -> float:
    dot = abs(float(np.dot(first_wxyz, second_wxyz)))
    return 2.0 * math.acos(min(1.0, dot / (np.linalg.norm(first_wxyz) * np.linalg.norm(second_wxyz))))


def trajectory_segments(goal: MotionGoal) -> tuple[range, ...]:
    """The key-pose index ranges a motion goal runs as one trajectory each (the module docstring)."""
    poses = goal.key_poses
    segments, first = [], 0
    for index, pose in enumerate(poses):
        settings = pose.settings
        last = index == len(poses) - 1
        gripper_changes = not last and poses[index + 1].gripper is not pose.gripper
        if last or settings.must_rest or settings.wait_for_gripper or gripper_changes:
            segments.append(range(first, index + 1))
            first = index + 1
    return tuple(segments)


def _describe_problem(problem: TrajectoryProblem, labels: list[str]) -> str:
    """One validation problem, naming the key pose of its waypoint (``labels``: each waypoint's)."""
    index = problem.waypoint_index
    if index is None or not 0 <= index < len(labels):
        return problem.description
    return f"waypoint {index} (key pose '{labels[index]}'): {problem.description}"


def fingerpad_distance_m(gripper_position_percent: float) -> float:
    """The distance between the finger pads' centres at a Robotiq position (0 open, 100 closed):
    linear in the position (approximate: the 2F-85 is a linkage)."""
    opening_m = ROBOTIQ_STROKE_M * (1.0 - min(100.0, max(0.0, gripper_position_percent)) / 100.0)
    return opening_m + FINGERPAD_CENTRES_BEYOND_GAP_M


class KortexRobot:
    """A Gen3 behind the Robot interface (see the module docstring).

    Lifecycle: built on an open connection (it reads the arm once and checks the tool frame),
    then goals as the Robot protocol says; the connection's owner closes it.

    Args:
        connection: The arm (:class:`~executive.backends.kortex.connection.KortexConnection`).
        base_frame: Where the arm's base lies in the world.
        clock: The robot clock, seconds (``time.monotonic``; tests drive their own).
        home_posture_rad: The posture primitives start from (the simulated arm's home).

    Raises:
        KortexError: The arm cannot be read, or its tool frame is not the grip site.
    """

    def __init__(
        self,
        connection: KortexConnection,
        base_frame: BaseFrame,
        *,
        clock: Callable[[], float] = time.monotonic,
        home_posture_rad: tuple[float, ...] = GEN3_HOME_POSTURE_RAD,
    ):
        self.connection = connection
        self.base_frame = base_frame
        self._clock = clock
        self._home_posture_rad = tuple(float(v) for v in home_posture_rad)
        problem = tool_frame_problem(connection.tool_transform())
        if problem is not None:
            raise KortexError(problem)
        self._epoch_s = clock()
        self._fault: str | None = None
        self._fault_kind: FaultKind | None = None
        self._fault_grace_until_s = -math.inf
        self._goal: MotionGoal | PostureGoal | None = None
        self._goal_counter = 0
        self._status: GoalStatus | None = None
        self._pose_index = 0
        self._reached: list[tuple[str, float]] = []
        self._gripper_sent: GripperCommand | None = None
        self._gripper_sent_s = -math.inf
        self._last_finger_percent: float | None = None
        self._finger_moved_s = -math.inf
        # The driver's own action (trajectory or posture): running until Kortex says it ended.
        self._action_running = False
        self._action_ended = False  # the latest action ended (ACTION_END), or none was needed
        self._expected_aborts = 0  # aborts that answer the driver's own Stop
        self._stop_sent_s: float | None = None  # when the driver's own Stop went out
        self._feedback: ArmFeedback | None = None
        self._feedback_s = -math.inf
        self._refresh()
        if self._feedback is None:
            raise KortexError(f"RefreshFeedback: {self._fault}")

    # -- Robot interface ---------------------------------------------------------------

    @property
    def home_posture_rad(self) -> tuple[float, ...]:
        return self._home_posture_rad

    def send_goal(self, goal: MotionGoal | PostureGoal) -> str:
        if self._status is not None and self._status.state is GoalState.RUNNING:
            raise RuntimeError(f"goal {self._status.goal_id} is still running; cancel it first")
        self._refresh()
        if self._fault is not None:
            raise RuntimeError(f"robot fault: {self._fault}")
        self._goal_counter += 1
        self._goal = goal
        now_s = self._now_s()
        self._goal_started_s = self._pose_started_s = now_s
        self._pose_index = 0
        self._reached = []
        self._status = GoalStatus(
            goal_id=f"goal-{self._goal_counter}", state=GoalState.RUNNING, key_pose_index=0, elapsed_s=0.0
        )
        if isinstance(goal, PostureGoal):
            self._posture_started = False
        else:
            self._segments = trajectory_segments(goal)
            self._segment_of = {index: number for number, span in enumerate(self._segments) for index in span}
            self._segment_started = -1  # the segment whose trajectory was started last
            self._begin_pose(now_s)
        return self._status.goal_id

    def poll(self) -> GoalStatus:
        if self._status is None:
            raise RuntimeError("no goal has been sent")
        if self._status.state is not GoalState.RUNNING:
            return self._status
        self._refresh()
        if self._status.state is not GoalState.RUNNING:  # a fault read just now ended it
            return self._status
        if isinstance(self._goal, PostureGoal):
            self._step_posture(self._goal)
        else:
            self._step_motion(self._goal)
        return self._status

    def cancel(self) -> None:
        if self._status is not None and self._status.state is GoalState.RUNNING:
            failure = self._halt(always=True)
            self._end(GoalState.CANCELED, "canceled" if failure is None else f"canceled; {failure}")

    def stop(self) -> None:
        failure = self._halt(always=True)
        if self._status is not None and self._status.state is GoalState.RUNNING:
            self._end(GoalState.CANCELED, "stopped" if failure is None else f"stopped; {failure}")

    def emergency_stop(self) -> None:
        """``ApplyEmergencyStop``: the arm stops and stays in fault until :meth:`clear_fault`;
        a running goal fails.

        Raises:
            KortexError: Kortex refused it (the arm may still move: use the hardware stop).
        """
        try:
            self.connection.apply_emergency_stop()
        except KortexError as error:
            self._latch(f"ApplyEmergencyStop failed: {error}", FaultKind.OFFLINE)
            raise
        if self._action_running:
            self._expected_aborts += 1  # it aborts
        self._action_running = False
        self._fault = "emergency stop applied (clear_fault to move again)"
        self._fault_kind = FaultKind.EMERGENCY_STOP
        if self._status is not None and self._status.state is GoalState.RUNNING:
            self._end(GoalState.FAILED, "emergency stop")

    def clear_fault(self) -> None:
        try:
            self.connection.clear_faults()
        except KortexError as error:
            self._fault = f"{self._fault or 'fault'}; ClearFaults failed: {error}"
            return
        self._fault = None
        self._fault_kind = None
        self._expected_aborts = 0
        self._fault_grace_until_s = self._clock() + CLEAR_FAULT_GRACE_S

    def state(self) -> RobotState:
        if self._clock() - self._feedback_s >= FEEDBACK_MAX_AGE_S:
            self._refresh()
        feedback = self._feedback
        assert feedback is not None  # read in __init__; a failed read keeps the last one
        position, quaternion = self.base_frame.to_world(feedback.tool_pose)
        percent = feedback.gripper_position_percent
        return RobotState(
            position_in_world_m=position,
            quaternion_wxyz_in_world=quaternion,
            fingerpad_distance_m=fingerpad_distance_m(0.0 if percent is None else percent),
            joint_positions_rad=tuple(_wrap_rad(math.radians(v)) for v in feedback.actuator_positions_deg),
            time_s=self._feedback_s - self._epoch_s,
            fault=self._fault,
            fault_kind=None if self._fault is None else (self._fault_kind or FaultKind.CONTROLLER).value,
            closed_fingerpad_distance_m=fingerpad_distance_m(100.0),
        )

    # -- reading the arm ---------------------------------------------------------------

    def _now_s(self) -> float:
        return self._feedback_s

    def _refresh(self) -> None:
        """Reads the arm and the queued notifications; latches what is a fault."""
        try:
            feedback = self.connection.refresh_feedback()
            events = self.connection.take_action_events()
        except KortexError as error:
            self._latch(f"Kortex API error: {error}", FaultKind.OFFLINE)
            return
        self._feedback = feedback
        self._feedback_s = self._clock()
        for event in events:
            self._take(event)
        in_fault = feedback.arm_state == "ARMSTATE_IN_FAULT" or feedback.fault_bank_a or feedback.fault_bank_b
        if in_fault and self._feedback_s >= self._fault_grace_until_s and self._fault is None:
            self._latch(
                f"arm in fault ({feedback.arm_state}, fault bank A 0x{feedback.fault_bank_a:x}, "
                f"B 0x{feedback.fault_bank_b:x})"
            )
        self._track_fingers(feedback)

    def _take(self, event: ActionEvent) -> None:
        if event.action_type is not None and event.action_type not in MOTION_ACTIONS:
            return  # e.g. a gripper command's own notifications
        if event.event == "ACTION_START":
            self._expected_aborts = 0  # a stopped action's abort comes before the next one starts
        elif event.event == "ACTION_END":
            self._action_running = False
            self._action_ended = True
            self._expected_aborts = 0  # an action that ended sends no abort
        elif event.event.endswith("_ABORT"):
            self._action_running = False
            if self._expected_aborts > 0:
                self._expected_aborts -= 1
            else:
                details = f": {event.abort_details}" if event.abort_details else ""
                self._latch(f"Kortex aborted the motion ({event.event}{details})")

    def _latch(self, fault: str, kind: FaultKind = FaultKind.CONTROLLER) -> None:
        """Latches ``fault`` of ``kind`` (the first one stays until cleared) and fails a running
        goal. The arm's own fault banks are not decoded, so they read as ``controller``
        (unrecoverable); a failed Kortex call reads as ``offline``."""
        if self._fault is None:
            self._fault = fault
            self._fault_kind = kind
        if self._status is not None and self._status.state is GoalState.RUNNING:
            self._end(GoalState.FAILED, fault)

    def _track_fingers(self, feedback: ArmFeedback) -> None:
        percent = feedback.gripper_position_percent
        if percent is None:
            return
        if (
            self._last_finger_percent is None
            or abs(percent - self._last_finger_percent) > FINGER_MOVING_PERCENT
        ):
            self._last_finger_percent = percent
            self._finger_moved_s = self._feedback_s

    def _fingers_stopped(self, now_s: float) -> bool:
        return now_s - self._gripper_sent_s >= FINGER_REST_S and now_s - self._finger_moved_s >= FINGER_REST_S

    # -- commanding the arm ------------------------------------------------------------

    def _call(self, what: str, function, *args) -> bool:
        """Calls the connection; a Kortex error latches a fault (and fails the goal)."""
        try:
            function(*args)
        except KortexError as error:
            self._latch(f"Kortex API error: {what}: {error}", FaultKind.OFFLINE)
            return False
        return True

    def _halt(self, *, always: bool = False) -> str | None:
        """``Stop`` where the driver's action runs (``always``: in any case); why it failed, or None."""
        if not (always or self._action_running):
            return None
        try:
            self.connection.stop()
        except KortexError as error:
            self._latch(f"Kortex API error: Stop: {error}", FaultKind.OFFLINE)
            return f"Stop failed: {error}"
        if self._action_running:
            self._expected_aborts += 1
            self._stop_sent_s = self._now_s()
        return None

    def _send_gripper(self, command: GripperCommand, now_s: float) -> None:
        if command is self._gripper_sent:
            return
        if self._call("SendGripperCommand", self.connection.send_gripper_position, GRIPPER_POSITION[command]):
            self._gripper_sent = command
            self._gripper_sent_s = now_s

    # -- goals -------------------------------------------------------------------------

    def _end(self, state: GoalState, reason: str | None) -> None:
        assert self._status is not None
        self._status = GoalStatus(
            goal_id=self._status.goal_id,
            state=state,
            key_pose_index=self._pose_index,
            elapsed_s=self._now_s() - self._goal_started_s,
            reason=reason,
            reached=tuple(self._reached),
        )

    def _update_status(self) -> None:
        self._end(GoalState.RUNNING, None)

    def _fail(self, reason: str) -> None:
        """Ends the goal FAILED and stops the driver's action."""
        self._end(GoalState.FAILED, reason)
        self._halt()

    def _measured_pose(self) -> tuple[np.ndarray, np.ndarray]:
        assert self._feedback is not None
        position, quaternion = self.base_frame.to_world(self._feedback.tool_pose)
        return np.array(position), np.array(quaternion)

    # -- motion goals ------------------------------------------------------------------

    def _begin_pose(self, now_s: float) -> None:
        """The current key pose becomes the one approached: its gripper command goes out."""
        pose = self._goal.key_poses[self._pose_index]
        self._pose_started_s = now_s
        self._send_gripper(pose.gripper, now_s)

    def _ready_to_move(self, now_s: float) -> bool:
        """Whether the next trajectory or action may start: none of the driver's still runs
        (one that does is stopped, and its abort awaited for :data:`STOP_WAIT_S` at most)."""
        if not self._action_running:
            return True
        if self._stop_sent_s is None:
            self._halt()
            return False
        return now_s - self._stop_sent_s >= STOP_WAIT_S  # Kortex's abort may be lost: go on

    def _start_segment(self, goal: MotionGoal, now_s: float) -> None:
        """Validates and executes the trajectory of the current pose's segment."""
        number = self._segment_of[self._pose_index]
        self._segment_started = number
        self._stop_sent_s = None
        span = range(self._pose_index, self._segments[number].stop)
        waypoints, pose_of_waypoint = self._waypoints(goal, span)
        if not waypoints:  # nothing to move (a dwell): the poses are judged where the arm is
            self._action_ended = True
            return
        try:
            problems = self.connection.validate_waypoints(waypoints)
        except KortexError as error:
            self._latch(f"Kortex API error: ValidateWaypointList: {error}")
            return
        if problems:
            labels = ", ".join(repr(goal.key_poses[index].label) for index in span)
            described = "; ".join(
                _describe_problem(problem, [goal.key_poses[index].label for index in pose_of_waypoint])
                for problem in problems
            )
            self._end(
                GoalState.FAILED, f"Kortex refused the trajectory through key poses {labels}: {described}"
            )
            return
        self._action_ended = False
        if self._call("ExecuteWaypointTrajectory", self.connection.execute_waypoints, waypoints):
            self._action_running = True

    def _waypoints(self, goal: MotionGoal, span: range) -> tuple[list[CartesianWaypoint], list[int]]:
        """The Cartesian waypoints of key poses ``span`` from the arm's current pose, and the
        key pose index of each."""
        previous_position, previous_quaternion = self._measured_pose()
        targets: list[tuple[int, KeyPose, KortexPose]] = []
        for index in span:
            pose = goal.key_poses[index]
            position = np.array(pose.position_in_world_m)
            quaternion = np.array(pose.quaternion_wxyz_in_world)
            moved_m = float(np.linalg.norm(position - previous_position))
            turned_deg = math.degrees(_angle_between_rad(quaternion, previous_quaternion))
            if moved_m < NO_MOTION_M and turned_deg < NO_MOTION_DEG:
                continue
            targets.append(
                (
                    index,
                    pose,
                    self.base_frame.to_base(pose.position_in_world_m, pose.quaternion_wxyz_in_world),
                )
            )
            previous_position, previous_quaternion = position, quaternion
        waypoints = []
        for number, (_, pose, target) in enumerate(targets):
            settings = pose.settings
            blending_m = 0.0
            if 0 < number < len(targets) - 1 and not settings.must_rest:
                before_m = math.dist(targets[number - 1][2].position_m, target.position_m)
                after_m = math.dist(target.position_m, targets[number + 1][2].position_m)
                blending_m = max(0.0, min(settings.tolerance_m, 0.5 * before_m, 0.5 * after_m))
            waypoints.append(
                CartesianWaypoint(
                    name=pose.label,
                    pose=target,
                    blending_radius_m=blending_m,
                    maximum_linear_velocity_m_s=settings.max_speed_m_s,
                    maximum_angular_velocity_deg_s=MAX_ANGULAR_SPEED_DEG_S,
                )
            )
        return waypoints, [index for index, _, _ in targets]

    def _step_motion(self, goal: MotionGoal) -> None:
        now_s = self._now_s()
        segment = self._segment_of[self._pose_index]
        if self._segment_started < segment:
            if not self._ready_to_move(now_s):
                self._check_times(goal, now_s, waiting=True)
                return
            self._start_segment(goal, now_s)
            if self._status.state is not GoalState.RUNNING:
                return
        if self._check_times(goal, now_s, waiting=False):
            return
        self._update_status()

    def _check_times(self, goal: MotionGoal, now_s: float, *, waiting: bool) -> bool:
        """Judges the current pose (reached, timed out) and the goal's time; whether it ended."""
        pose = goal.key_poses[self._pose_index]
        settings = pose.settings
        if now_s - self._goal_started_s > goal.timeout_s:
            self._fail(f"exceeded the {goal.timeout_s:g} s time limit at key pose '{pose.label}'")
            return True
        position, quaternion = self._measured_pose()
        position_error_m = float(np.linalg.norm(np.array(pose.position_in_world_m) - position))
        orientation_error_rad = _angle_between_rad(np.array(pose.quaternion_wxyz_in_world), quaternion)
        segment = self._segments[self._segment_of[self._pose_index]]
        ends_segment = self._pose_index == segment.stop - 1
        assert self._feedback is not None
        at_target = (
            not waiting
            and 0.0 < settings.tolerance_m
            and 0.0 < settings.tolerance_rad
            and position_error_m <= settings.tolerance_m
            and orientation_error_rad <= settings.tolerance_rad
            and (not ends_segment or self._action_ended)
            and (not settings.must_rest or self._feedback.tool_speed_m_s <= REST_SPEED_M_S)
            and (not settings.wait_for_gripper or self._fingers_stopped(now_s))
        )
        # Kortex drove through a via point the feedback did not catch within tolerance.
        passed = not waiting and not ends_segment and self._action_ended and not settings.must_rest
        timed_out = now_s - self._pose_started_s > settings.timeout_s
        if at_target or passed or (timed_out and not settings.required):
            return self._advance(now_s, stop_short=not (at_target or passed))
        if timed_out:
            self._fail(
                f"key pose '{pose.label}' not reached within {settings.timeout_s:g} s "
                f"({position_error_m * 1000:.0f} mm, {math.degrees(orientation_error_rad):.1f} deg off)"
            )
            return True
        return False

    def _advance(self, now_s: float, *, stop_short: bool) -> bool:
        """The current pose is reached (or given up, ``stop_short``): on to the next; whether
        the goal ended."""
        goal = self._goal
        pose = goal.key_poses[self._pose_index]
        self._reached.append((pose.label, now_s - self._goal_started_s))
        if stop_short and self._action_running:
            # Kortex would go on driving at the pose given up: hold the arm short of it and run
            # the rest of the poses from there (as the simulator's setpoint moves on).
            self._halt()
            self._segment_started = self._segment_of[self._pose_index] - 1
        self._pose_index += 1
        if self._pose_index == len(goal.key_poses):
            self._end(GoalState.SUCCEEDED, None)
            return True
        self._begin_pose(now_s)
        return False

    # -- posture goals -----------------------------------------------------------------

    def _joint_error_rad(self, goal: PostureGoal) -> float:
        assert self._feedback is not None
        current = [math.radians(v) for v in self._feedback.actuator_positions_deg]
        if len(current) != len(goal.joint_positions_rad):
            return math.inf
        return max(abs(_wrap_rad(t - c)) for t, c in zip(goal.joint_positions_rad, current))

    def _start_posture(self, goal: PostureGoal) -> None:
        assert self._feedback is not None
        self._posture_started = True
        self._stop_sent_s = None
        joints = len(self._feedback.actuator_positions_deg)
        if len(goal.joint_positions_rad) != joints:
            self._end(
                GoalState.FAILED, f"posture of {len(goal.joint_positions_rad)} joints for an arm of {joints}"
            )
            return
        if self._joint_error_rad(goal) <= goal.tolerance_rad:
            self._action_ended = True  # already there: nothing to move
            return
        self._action_ended = False
        target_deg = [math.degrees(v) % 360.0 for v in goal.joint_positions_rad]
        if self._call("ExecuteAction(reach_joint_angles)", self.connection.reach_joint_angles, target_deg):
            self._action_running = True

    def _step_posture(self, goal: PostureGoal) -> None:
        now_s = self._now_s()
        if not self._posture_started:
            if self._ready_to_move(now_s):
                self._start_posture(goal)
                if self._status.state is not GoalState.RUNNING:
                    return
        error_rad = self._joint_error_rad(goal)
        if self._posture_started and error_rad <= goal.tolerance_rad and self._action_ended:
            self._reached.append(("posture", now_s - self._goal_started_s))
            self._end(GoalState.SUCCEEDED, None)
        elif now_s - self._goal_started_s > goal.timeout_s:
            self._fail(
                f"posture not reached within {goal.timeout_s:g} s ({math.degrees(error_rad):.1f} deg off)"
            )
        else:
            self._update_status()
