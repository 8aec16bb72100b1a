"""The small robot interface skills execute against: goal, poll, cancel, state, stop.

Nothing here blocks. A behavior-tree leaf sends a goal once, then polls it once per tick; the
simulator advances a bounded number of control steps per poll, a real arm reports the
progress of a motion it runs by itself. One goal at a time.

Lifecycle of a goal: ``send_goal`` -> ``poll`` returns RUNNING ... until SUCCEEDED, FAILED
(with a reason) or CANCELED (after ``cancel``). ``stop`` halts the arm at once and leaves it
holding still; ``state`` reads the arm at any time.

Faults are typed (:class:`FaultKind`). A recoverable one (the arm touched a fixture, the item
dropped out of the hand, a grasp closed on nothing) ends the running skill: the execution
clears it, backs the arm out along the way it came and fails the attempt, so the cell's retry
and fallbacks take over (:mod:`skills.execution`). An unrecoverable one (the robot offline,
stalled, an emergency stop, any other controller fault) stops the tree and asks the operator.
A backend that cannot say which kind it has reports :attr:`FaultKind.CONTROLLER`.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Protocol


class GripperCommand(enum.Enum):
    """What the gripper does while a key pose is approached."""

    OPEN = "open"
    CLOSE = "close"


class FaultKind(enum.Enum):
    """Why the arm or a skill stopped; :attr:`recoverable` says who handles it."""

    FIXTURE_CONTACT = "fixture_contact"  # an arm link touched the shelf, the table, a wall
    DROPPED_ITEM = "dropped_item"  # the fingers closed past the item's thickness while carrying it
    MISSED_GRASP = "missed_grasp"  # the grasp closed on nothing
    OFFLINE = "offline"  # the robot's driver stopped answering
    STALLED = "stalled"  # the arm does not move although commanded
    EMERGENCY_STOP = "emergency_stop"
    CONTROLLER = "controller"  # any other fault the arm's controller reports

    @property
    def recoverable(self) -> bool:
        """The skill backs out and the cell's fallback runs (else: stop and ask the operator)."""
        return self in RECOVERABLE_FAULTS


RECOVERABLE_FAULTS = frozenset({FaultKind.FIXTURE_CONTACT, FaultKind.DROPPED_ITEM, FaultKind.MISSED_GRASP})


def fault_kind_of(name: str | None) -> FaultKind:
    """The kind named ``name`` (a :attr:`RobotState.fault_kind`); an unknown or missing name
    is :attr:`FaultKind.CONTROLLER` (unrecoverable: the safe reading)."""
    try:
        return FaultKind(name)
    except ValueError:
        return FaultKind.CONTROLLER


@dataclass(frozen=True)
class KeyPoseSettings:
    """How a key pose is approached and when it counts as reached.

    Attributes:
        label: What the pose is for (``approach``, ``sweep``, ``grasp`` ...).
        gripper: Gripper command held from this key pose on.
        max_speed_m_s: Speed of the moving target towards this pose.
        tolerance_m: Position error under which the pose counts as reached.
        tolerance_rad: Orientation error under which the pose counts as reached.
        timeout_s: Time allowed for this pose before ``required`` decides.
        required: Fail the goal if not reached in time; otherwise move on (a push into
            an object may legitimately stop short).
        gain: Scales the position error fed to the controller beyond the target (a gain
            above 1 presses on, e.g. to overcome friction at the end of a push): along the
            direction of travel towards this pose where ``cross_gain`` is set, in every
            direction where it is None.
        cross_gain: Scales the position error across the direction of travel (None: as
            ``gain``); 1 with a ``gain`` above 1 presses along the way only.
        rotation_gain: Scales the orientation error fed to the controller (above 1 holds
            the hand's orientation stiffer against a contact's torque).
        wait_for_gripper: Wait until the fingers stop moving before counting it reached.
        must_rest: Also require the grip site to be nearly at rest (precise poses); via
            points only need to be within tolerance.
    """

    label: str
    gripper: GripperCommand
    max_speed_m_s: float = 0.2
    tolerance_m: float = 0.01
    tolerance_rad: float = 0.05
    timeout_s: float = 3.0
    required: bool = True
    gain: float = 1.0
    cross_gain: float | None = None
    rotation_gain: float = 1.0
    wait_for_gripper: bool = False
    must_rest: bool = True


@dataclass(frozen=True)
class KeyPose:
    """A pose the end effector must pass through.

    Attributes:
        position_in_world_m: Grip-site target, shape (3,).
        quaternion_wxyz_in_world: Grip-site orientation target, shape (4,).
        settings: How it is approached and when it counts as reached.
    """

    position_in_world_m: tuple[float, float, float]
    quaternion_wxyz_in_world: tuple[float, float, float, float]
    settings: KeyPoseSettings

    @property
    def label(self) -> str:
        """The settings' label."""
        return self.settings.label

    @property
    def gripper(self) -> GripperCommand:
        """The settings' gripper command."""
        return self.settings.gripper


@dataclass(frozen=True)
class MotionGoal:
    """Move the end effector through key poses, within ``timeout_s`` in all."""

    key_poses: tuple[KeyPose, ...]
    timeout_s: float


def hold_goal(state: RobotState, gripper: GripperCommand, duration_s: float) -> MotionGoal:
    """A goal that holds the end effector where ``state`` has it for ``duration_s``.

    One key pose at the current pose with a zero tolerance, so it is never "reached", and
    ``required=False``, so its timeout ends it as succeeded: a dwell on any robot that
    implements the key-pose semantics.
    """
    pose = KeyPose(
        position_in_world_m=tuple(state.position_in_world_m),
        quaternion_wxyz_in_world=tuple(state.quaternion_wxyz_in_world),
        settings=KeyPoseSettings(
            "settle", gripper, tolerance_m=0.0, tolerance_rad=0.0, timeout_s=duration_s, required=False
        ),
    )
    return MotionGoal(key_poses=(pose,), timeout_s=duration_s + 1.0)


@dataclass(frozen=True)
class PostureGoal:
    """Move the arm's joints to a posture (joint-space; undoes the drift of redundant OSC).

    Attributes:
        joint_positions_rad: Target of each arm joint, shape (n_joints,).
        timeout_s: Time allowed.
        tolerance_rad: Largest joint error that counts as reached.
    """

    joint_positions_rad: tuple[float, ...]
    timeout_s: float = 4.0
    tolerance_rad: float = 0.03


class GoalState(enum.Enum):
    """Where a goal stands."""

    RUNNING = "running"
    SUCCEEDED = "succeeded"
    FAILED = "failed"
    CANCELED = "canceled"


@dataclass(frozen=True)
class GoalStatus:
    """Progress of the current goal.

    Attributes:
        goal_id: The id ``send_goal`` returned.
        state: RUNNING until it ends.
        key_pose_index: Index of the key pose being approached (0 for posture goals).
        elapsed_s: Robot time since the goal started.
        reason: Why it failed or was canceled; None otherwise.
        reached: Labels of key poses reached so far, with the robot time each was reached.
    """

    goal_id: str
    state: GoalState
    key_pose_index: int
    elapsed_s: float
    reason: str | None = None
    reached: tuple[tuple[str, float], ...] = field(default_factory=tuple)


@dataclass(frozen=True)
class RobotState:
    """What the arm reports about itself.

    Attributes:
        position_in_world_m: Grip-site position, shape (3,).
        quaternion_wxyz_in_world: Grip-site orientation, shape (4,).
        fingerpad_distance_m: Distance between the finger pads' centres.
        joint_positions_rad: Arm joint positions.
        time_s: Robot clock.
        fault: A fault that stops all motion (collision, limit), or None.
        fault_kind: Its :class:`FaultKind` value (None without a fault; a fault without a
            kind reads as ``controller``, see :func:`fault_kind_of`).
        closed_fingerpad_distance_m: ``fingerpad_distance_m`` of the gripper closed on
            nothing (the pads' own thickness; None where the robot does not say): a grasp
            that closes to about it holds nothing, whatever the item's shape.
    """

    position_in_world_m: tuple[float, float, float]
    quaternion_wxyz_in_world: tuple[float, float, float, float]
    fingerpad_distance_m: float
    joint_positions_rad: tuple[float, ...]
    time_s: float
    fault: str | None = None
    fault_kind: str | None = None
    closed_fingerpad_distance_m: float | None = None


class Robot(Protocol):
    """The arm, as skills see it (the simulator and a zenoh-connected Gen3 implement it)."""

    def send_goal(self, goal: MotionGoal | PostureGoal) -> str:
        """Starts ``goal`` and returns its id. Raises RuntimeError if one is running."""
        ...

    def poll(self) -> GoalStatus:
        """Progress of the current goal; never blocks for long."""
        ...

    def cancel(self) -> None:
        """Ends the current goal as CANCELED, leaving the arm holding still."""
        ...

    def state(self) -> RobotState:
        """The arm's current state."""
        ...

    def stop(self) -> None:
        """Stops all motion at once (cancels any goal)."""
        ...

    def clear_fault(self) -> None:
        """Acknowledges a fault so goals can be sent again (Kortex: ClearFaults)."""
        ...

    @property
    def home_posture_rad(self) -> tuple[float, ...]:
        """The arm's home joint posture, where primitives start."""
        ...
