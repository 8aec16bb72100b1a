"""Executing one primitive on a :class:`~skills.robot.Robot`, without ever blocking.

Lifecycle: ``SkillExecution(...)``, then ``start()`` once (perceives, builds the first goal,
sends it), then ``tick()`` once per behavior-tree tick until it returns a terminal state;
``cancel()`` at any time cancels the robot's goal. Each tick polls the robot once.

Phases: a joint-space posture reset (redundant OSC drifts between primitives; the next one
then starts elbow-flipped), a rise straight up where the straight way to the first key pose
would pass through a shelf object (tall objects stand out of the shelf's front, and the
fingers ran into them), then the primitive's key poses. Transport runs its key poses in
two goals: after the grasp it checks the fingers really hold the item, measures how the item
hangs in the hand, and regenerates the rest with the same key-pose function. While it holds
the item it watches the finger gap: fingers that close on nothing (the robot's
``closed_fingerpad_distance_m``) mean the item slipped out, and the skill stops and says so. The whole skill must finish within its
``timeout_s`` (the paper's T_skl).

A recoverable fault (:class:`skills.robot.FaultKind`: an arm link touched a fixture, the item
dropped out of the hand, the grasp closed on nothing) does not end the execution at once: it
clears the robot's fault, backs the arm out (straight up to the height it came in at, then
back through the high key poses it had reached, in reverse: the way it came), and then fails with the fault in its reason and
:attr:`ExecutionRecord.fault`, so the tree's retry and fallbacks take over from a safe pose.
An unrecoverable fault fails at once and leaves the fault set (the tree's fault guard then
stops the run for the operator). A recoverable one during the back-out is cleared and the way
back goes on from where it stopped, at most :data:`BACK_OUT_MAX_CLEARS` times; after that,
or for an unrecoverable one, the fault stays set.

After the last key pose (with ``settle``), the arm holds still while the scene settles: it
perceives every :data:`SETTLE_STEP_S` and ends once no object moved more than
:data:`SETTLE_TOLERANCE_M` / :data:`SETTLE_TOLERANCE_DEG` since the last look, or after
:data:`SETTLE_MAX_S`. A swept stack can still be tipping when the arm leaves: measured
right away it passed at 6 deg, a second later its outer object lay at 49 deg.
"""

from __future__ import annotations

import enum
import logging
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from skills.context import SkillContext
from skills.parameter_spaces import ParameterSpace
from skills.primitive import Primitive
from skills.robot import (
    FaultKind,
    GoalState,
    GripperCommand,
    KeyPose,
    KeyPoseSettings,
    MotionGoal,
    PostureGoal,
    Robot,
    fault_kind_of,
    hold_goal,
)
from skills.scene import SceneState

logger = logging.getLogger(__name__)

SLIP_MARGIN_M = 0.006  # fingers within this of closed on nothing (or, where that is unknown,
# this far past the item's thickness): nothing is in the hand
POSTURE_TIMEOUT_S = 4.0
SETTLE_STEP_S = 0.25  # robot time between two looks while the scene settles
SETTLE_TOLERANCE_M = 0.002  # ... settled once no object moved more than this between looks
SETTLE_TOLERANCE_DEG = 1.0  # ... nor turned more than this
SETTLE_MAX_S = 3.0  # stop waiting after this long (the verification then measures what it finds)
# NB: a way this close to a shelf object's box goes over it: about the closed fingers' half
# thickness. On the heuristic's first sweep the straight way clears every shelf_035 scene by
# 75-98 mm and shelf_018's by -3 to 68 mm (2 of 20 closer than this); in the suite cells whose
# fingers stuck short of 'above' it passed 7-14 mm inside a box.
TRANSIT_CLEARANCE_M = 0.01
TRANSIT_MIN_RISE_M = 0.02  # ... by rising first, where the first key pose lies this much higher
TRANSIT_TIMEOUT_S = 3.0  # robot time for the rise
TRANSIT_SAMPLE_M = 0.01  # the way is checked at points this far apart
BACK_OUT_SPEED_M_S = 0.1  # backing out of a fault: slow, through the reached key poses in reverse
BACK_OUT_POSE_TIMEOUT_S = 3.0  # per pose (robot time); a pose not reached in time is passed
BACK_OUT_TIMEOUT_S = 12.0  # the whole back-out (robot time), beyond the skill's T_skl
BACK_OUT_HEIGHT_TOLERANCE_M = 0.01  # reached poses this close below the highest count as at its height
# A recoverable fault during the back-out (the wrist grazing the wall it backs away from) is
# cleared and the way back goes on from the pose it stopped at, at most this many times; then
# the fault stays set for the operator. Without it the fault stayed set after one graze, and
# the step's retry and fallbacks could not start.
BACK_OUT_MAX_CLEARS = 2


class ExecutionState(enum.Enum):
    """Where an execution stands."""

    RUNNING = "running"
    SUCCEEDED = "succeeded"
    FAILED = "failed"
    CANCELED = "canceled"


@dataclass
class ExecutionRecord:
    """What an execution did (filled as it runs).

    Attributes:
        key_poses: The key poses sent, in order (transport's phase 2 as regenerated).
        reached: (label, robot time since start) of every key pose reached.
        reason: Why it failed or was canceled.
        duration_s: Robot time from start to end.
        hang_length_m: Transport only: the hang length measured after the grasp.
        settle_s: Robot time spent waiting for the scene to settle after the last key pose.
        settled: Whether it settled within :data:`SETTLE_MAX_S` (None without settling).
        fault: The recoverable fault it backed out of, or an unrecoverable one it stopped on
            (None without a fault).
        backed_out: Whether the back-out after a recoverable fault ended with the fault clear.
        back_out_clears: Faults during the back-out that were cleared and gone on from.
        rose_m: How far the arm rose before going over the shelf objects (None: the straight
            way was clear, or no posture reset).
    """

    key_poses: list[KeyPose] = field(default_factory=list)
    reached: list[tuple[str, float]] = field(default_factory=list)
    reason: str | None = None
    duration_s: float = 0.0
    hang_length_m: float | None = None
    settle_s: float = 0.0
    settled: bool | None = None
    fault: FaultKind | None = None
    backed_out: bool | None = None
    back_out_clears: int = 0
    rose_m: float | None = None


def way_meets_objects(
    start_m: np.ndarray, end_m: np.ndarray, scene: SceneState, clearance_m: float = TRANSIT_CLEARANCE_M
) -> bool:
    """Whether the straight segment from ``start_m`` to ``end_m`` (world, m) passes within
    ``clearance_m`` of a shelf object's box (checked every :data:`TRANSIT_SAMPLE_M`)."""
    start_m, end_m = np.asarray(start_m, dtype=float), np.asarray(end_m, dtype=float)
    samples = max(2, int(np.ceil(np.linalg.norm(end_m - start_m) / TRANSIT_SAMPLE_M)) + 1)
    points = start_m + np.linspace(0.0, 1.0, samples)[:, None] * (end_m - start_m)  # (N, 3)
    for obj in scene.objects:
        if obj.role != "shelf":
            continue
        local = (
            points - np.asarray(obj.position_in_world_m)
        ) @ obj.rotation_in_world()  # (N, 3), object frame
        half = np.asarray(obj.size_m) / 2 + clearance_m
        if np.any(np.all(np.abs(local) <= half, axis=1)):
            return True
    return False


def _moved(before: SceneState, after: SceneState) -> tuple[float, float]:
    """Largest displacement (m) and rotation (deg) of any object between two scenes."""
    from scipy.spatial.transform import Rotation

    moved_m, turned_deg = 0.0, 0.0
    old = {obj.name: obj for obj in before.objects}
    for obj in after.objects:
        if obj.name not in old:
            continue
        previous = old[obj.name]
        moved_m = max(
            moved_m, float(np.linalg.norm(np.subtract(obj.position_in_world_m, previous.position_in_world_m)))
        )
        relative = obj.rotation_in_world() @ previous.rotation_in_world().T
        turned_deg = max(turned_deg, float(np.degrees(Rotation.from_matrix(relative).magnitude())))
    return moved_m, turned_deg


class SkillExecution:
    """One primitive with fixed parameters, run tick by tick.

    Args:
        robot: The arm.
        primitive: The primitive to run.
        space: Its parameter space in this cell.
        parameters: Physical parameters (validated here).
        perceive: Returns the current scene (ground truth in sim, vision later).
        context_of: Turns a scene into the primitive's context.
        timeout_s: T_skl, the time allowed for the whole primitive (robot time).
        reset_posture: Start with a joint-space posture reset.
        settle: After the last key pose, hold still until the scene settles (the module
            docstring). Off for data collection, whose last frame is the last key pose.
    """

    def __init__(
        self,
        robot: Robot,
        primitive: Primitive,
        space: ParameterSpace,
        parameters: dict[str, float],
        *,
        perceive: Callable[[], SceneState],
        context_of: Callable[[SceneState], SkillContext],
        timeout_s: float,
        reset_posture: bool = True,
        settle: bool = True,
    ):
        self.robot = robot
        self.primitive = primitive
        self.space = space
        self.parameters = space.validate(parameters)
        self.perceive = perceive
        self.context_of = context_of
        self.timeout_s = timeout_s
        self.reset_posture = reset_posture
        self.settle = settle
        self.record = ExecutionRecord()
        self._last_look: SceneState | None = None
        self._settle_started_s = 0.0
        self.state = ExecutionState.RUNNING
        self._phase = ""
        self._started_s = 0.0
        self._holding = False
        self._goal_poses: tuple[KeyPose, ...] = ()  # the key poses of the current goal
        self._path: list[KeyPose] = []  # key poses of earlier goals that were reached, in order
        self._fault_reason: str | None = None  # while backing out: why

    # -- lifecycle ---------------------------------------------------------------------

    def start(self) -> None:
        """Perceives and sends the first goal. Call once, before ``tick``."""
        self._started_s = self.robot.state().time_s
        self._scene_at_start = self.perceive()
        self.context = self.context_of(self._scene_at_start)
        if self.reset_posture:
            self._send("posture", PostureGoal(self.robot.home_posture_rad, timeout_s=POSTURE_TIMEOUT_S))
        else:
            self._send_key_poses()

    def tick(self) -> ExecutionState:
        """Polls the robot once and moves the execution on; never blocks for long."""
        if self.state is not ExecutionState.RUNNING:
            return self.state
        status = self.robot.poll()
        now_s = self.robot.state().time_s
        if self._phase == "back out":
            return self._backing_out(status)
        if status.state is GoalState.RUNNING:
            if self._holding and self._slipped(status.key_pose_index):
                self.robot.cancel()
                label = self._current_labels[status.key_pose_index]
                return self._back_out(
                    FaultKind.DROPPED_ITEM,
                    f"the item slipped out of the grasp at key pose '{label}'",
                    status.key_pose_index,
                )
            if now_s - self._started_s > self.timeout_s:
                self.robot.cancel()
                if self._phase == "settle":  # the motion is done; only the waiting ran out
                    self.record.settled = False
                    return self._finish(ExecutionState.SUCCEEDED, None)
                return self._finish(ExecutionState.FAILED, f"exceeded T_skl = {self.timeout_s:g} s")
            return self.state
        self.record.reached.extend((label, self._offset_s + t) for label, t in status.reached)
        if status.state is GoalState.CANCELED:
            return self._finish(ExecutionState.CANCELED, status.reason or "canceled")
        if status.state is GoalState.FAILED:
            reason = f"{self._phase}: {status.reason}"
            state = self.robot.state()
            if state.fault is not None:
                kind = fault_kind_of(state.fault_kind)
                if kind.recoverable:
                    return self._back_out(kind, reason, status.key_pose_index)
                self.record.fault = kind
            return self._finish(ExecutionState.FAILED, reason)
        self._path.extend(self._goal_poses)
        return self._next_phase()

    @property
    def settling(self) -> bool:
        """The motion is done and the arm holds still while the scene settles."""
        return self.state is ExecutionState.RUNNING and self._phase == "settle"

    def cancel(self) -> None:
        """Cancels the robot's goal; the execution ends CANCELED."""
        if self.state is ExecutionState.RUNNING:
            self.robot.cancel()
            self._finish(ExecutionState.CANCELED, "canceled")

    # -- internals ---------------------------------------------------------------------

    def _remaining_s(self) -> float:
        return max(0.1, self.timeout_s - (self.robot.state().time_s - self._started_s))

    def _send(self, phase: str, goal: MotionGoal | PostureGoal) -> None:
        self._phase = phase
        self._offset_s = self.robot.state().time_s - self._started_s
        if isinstance(goal, MotionGoal):
            self.record.key_poses.extend(goal.key_poses)
            self._current_labels = [pose.label for pose in goal.key_poses]
        self._goal_poses = goal.key_poses if isinstance(goal, MotionGoal) else ()
        self.robot.send_goal(goal)

    def _send_transit(self) -> bool:
        """After the posture reset: where the straight way to the first key pose passes
        through a shelf object (:func:`way_meets_objects`), rises straight up to that pose's
        height first (not a key pose: nothing is recorded, nothing retraced on a back-out).
        Returns whether it was sent."""
        first = self.primitive.motion_goal(
            self.context, self.parameters, self.space.names, timeout_s=self._remaining_s(), stop=1
        ).key_poses[0]
        here = np.asarray(self.robot.state().position_in_world_m, dtype=float)
        target = np.asarray(first.position_in_world_m, dtype=float)
        rise_m = float(target[2] - here[2])
        if rise_m <= TRANSIT_MIN_RISE_M or not way_meets_objects(here, target, self._scene_at_start):
            return False
        self.record.rose_m = rise_m
        logger.info("the way to '%s' meets a shelf object: rising %.0f mm first", first.label, rise_m * 1000)
        up = KeyPose(
            position_in_world_m=(float(here[0]), float(here[1]), float(target[2])),
            quaternion_wxyz_in_world=first.quaternion_wxyz_in_world,
            settings=KeyPoseSettings(
                "transit: up",
                first.gripper,
                max_speed_m_s=first.settings.max_speed_m_s,
                tolerance_m=0.02,
                tolerance_rad=0.1,
                timeout_s=TRANSIT_TIMEOUT_S,
                required=False,
                must_rest=False,
            ),
        )
        self._phase = "transit"
        self._offset_s = self.robot.state().time_s - self._started_s
        self._goal_poses = ()
        self.robot.send_goal(MotionGoal(key_poses=(up,), timeout_s=TRANSIT_TIMEOUT_S))
        return True

    def _send_key_poses(self) -> None:
        split = getattr(self.primitive, "phase_2_first_pose", None)
        goal = self.primitive.motion_goal(
            self.context, self.parameters, self.space.names, timeout_s=self._remaining_s(), stop=split
        )
        self._send("grasp" if split else "key poses", goal)

    def _next_phase(self) -> ExecutionState:
        split = getattr(self.primitive, "phase_2_first_pose", None)
        if self._phase == "posture":
            if not self._send_transit():
                self._send_key_poses()
            return self.state
        if self._phase == "transit":
            self._send_key_poses()
            return self.state
        if self._phase == "grasp" and split is not None:
            return self._start_phase_2(split)
        self._holding = False
        if not self.settle:
            return self._finish(ExecutionState.SUCCEEDED, None)
        return self._settle_step()

    def _settle_step(self) -> ExecutionState:
        """One look at the scene while the arm holds still; ends the execution once settled."""
        now_s = self.robot.state().time_s
        scene = self.perceive()
        if self._phase != "settle":
            self._settle_started_s = now_s
        else:
            moved_m, turned_deg = _moved(self._last_look, scene)
            waited_s = now_s - self._settle_started_s
            self.record.settle_s = waited_s
            if moved_m <= SETTLE_TOLERANCE_M and turned_deg <= SETTLE_TOLERANCE_DEG:
                self.record.settled = True
                return self._finish(ExecutionState.SUCCEEDED, None)
            if waited_s >= SETTLE_MAX_S:
                self.record.settled = False
                return self._finish(ExecutionState.SUCCEEDED, None)
        self._last_look = scene
        self._phase = "settle"
        self._goal_poses = ()  # a dwell adds nothing to the way back
        self._offset_s = now_s - self._started_s
        self.robot.send_goal(hold_goal(self.robot.state(), self.record.key_poses[-1].gripper, SETTLE_STEP_S))
        return self.state

    def _holds_nothing(self) -> bool:
        """Whether the fingers hold nothing: closed to within ``SLIP_MARGIN_M`` of the robot's
        closed-on-nothing distance. Where the robot does not report that, closed this far past
        the item's thickness (a box's rule: a bottle held by its neck would read as empty)."""
        state = self.robot.state()
        if state.closed_fingerpad_distance_m is not None:
            return state.fingerpad_distance_m < state.closed_fingerpad_distance_m + SLIP_MARGIN_M
        return state.fingerpad_distance_m < float(self.context.item_size_m[2]) - SLIP_MARGIN_M

    def _start_phase_2(self, split: int) -> ExecutionState:
        thickness_m = float(self.context.item_size_m[2])
        gap_m = self.robot.state().fingerpad_distance_m
        if self._holds_nothing():
            return self._back_out(
                FaultKind.MISSED_GRASP,
                f"grasp missed: the fingers closed to {gap_m * 1000:.0f} mm on a {thickness_m * 1000:.0f} mm item",
                None,
            )
        hang_m = self._measure_hang()
        self.record.hang_length_m = hang_m
        context = self.context.with_hang_length(hang_m)
        goal = self.primitive.motion_goal(
            context, self.parameters, self.space.names, timeout_s=self._remaining_s(), first=split
        )
        self._holding = True
        self._release_index = next(i for i, pose in enumerate(goal.key_poses) if pose.label == "release")
        self._send("transport", goal)
        return self.state

    def _back_out(self, kind: FaultKind, reason: str, failed_index: int | None) -> ExecutionState:
        """Clears a recoverable fault and sends the arm back through the key poses it reached,
        in reverse. ``failed_index``: the current goal's key pose it failed on (the poses
        before it were reached); None when the whole current goal was done."""
        self.record.fault = kind
        if self.robot.state().fault is not None:
            self.robot.clear_fault()
            if self.robot.state().fault is not None:  # it did not clear: nothing more to try
                return self._finish(
                    ExecutionState.FAILED, f"{reason} ({kind.value}; the fault did not clear)"
                )
        reached = list(self._path)  # a finished goal's poses are in the path already
        if failed_index is not None:
            reached += self._goal_poses[:failed_index]
        gripper = GripperCommand.OPEN if kind is not FaultKind.FIXTURE_CONTACT else None
        poses = tuple(
            KeyPose(
                position_in_world_m=tuple(position),
                quaternion_wxyz_in_world=tuple(quaternion),
                settings=KeyPoseSettings(
                    f"back out: {label}",
                    gripper or self._gripper_now(),
                    max_speed_m_s=BACK_OUT_SPEED_M_S,
                    tolerance_m=0.02,
                    tolerance_rad=0.1,
                    timeout_s=BACK_OUT_POSE_TIMEOUT_S,
                    required=False,
                    must_rest=False,
                ),
            )
            for label, position, quaternion in self._way_back(reached)
        )
        self._holding = False
        self._fault_reason = f"{reason} ({kind.value})"
        if not poses:
            self.record.backed_out = True
            return self._finish(
                ExecutionState.FAILED, f"{self._fault_reason}; the arm holds where it stopped"
            )
        self._phase = "back out"
        self._goal_poses = poses
        self.robot.send_goal(MotionGoal(key_poses=poses, timeout_s=BACK_OUT_TIMEOUT_S))
        return self.state

    def _way_back(self, reached: list[KeyPose]) -> list[tuple[str, tuple, tuple]]:
        """(label, position, orientation) of the back-out: first straight up from where the arm
        is to the highest reached key pose's height (the shelf and the table are open above:
        a sideways move could drag along the wall it touched), then back through the reached
        key poses at that height, in reverse, to where the skill started."""
        if not reached:
            return []
        state = self.robot.state()
        top_m = max(pose.position_in_world_m[2] for pose in reached)
        x, y, z = state.position_in_world_m
        way = []
        if z < top_m - BACK_OUT_HEIGHT_TOLERANCE_M:
            way.append(("up", (x, y, top_m), tuple(state.quaternion_wxyz_in_world)))
        for pose in reversed(reached):
            if pose.position_in_world_m[2] >= top_m - BACK_OUT_HEIGHT_TOLERANCE_M:
                way.append((pose.label, pose.position_in_world_m, pose.quaternion_wxyz_in_world))
        return way

    def _gripper_now(self) -> GripperCommand:
        """The gripper command of the last key pose sent (what the gripper does now)."""
        return self.record.key_poses[-1].gripper if self.record.key_poses else GripperCommand.OPEN

    def _backing_out(self, status) -> ExecutionState:
        if status.state is GoalState.RUNNING:
            return self.state
        if status.state is GoalState.FAILED and self.robot.state().fault is not None:
            kind = fault_kind_of(self.robot.state().fault_kind)
            rest = self._goal_poses[status.key_pose_index :]
            if kind.recoverable and rest and self.record.back_out_clears < BACK_OUT_MAX_CLEARS:
                self.robot.clear_fault()
                if self.robot.state().fault is None:
                    self.record.back_out_clears += 1
                    logger.info("backing out: %s; cleared, going on from '%s'", status.reason, rest[0].label)
                    self._goal_poses = rest
                    self.robot.send_goal(MotionGoal(key_poses=rest, timeout_s=BACK_OUT_TIMEOUT_S))
                    return self.state
            self.record.backed_out = False
            self.record.fault = kind
            return self._finish(
                ExecutionState.FAILED, f"{self._fault_reason}; backing out failed: {status.reason}"
            )
        self.record.backed_out = True
        cleared = self.record.back_out_clears
        again = f" (touched again {cleared} time(s), cleared)" if cleared else ""
        return self._finish(
            ExecutionState.FAILED, f"{self._fault_reason}; backed out along the approach{again}"
        )

    def _measure_hang(self) -> float:
        """Distance along the item's long axis from the grip site to its far end."""
        scene = self.perceive()
        item = next(obj for obj in scene.objects if obj.role == "item")
        grip = np.array(self.robot.state().position_in_world_m)
        axis = item.rotation_in_world()[:, 1]
        centre = np.array(item.position_in_world_m)
        ends = [centre + axis * item.size_m[1] / 2, centre - axis * item.size_m[1] / 2]
        far_end = max(ends, key=lambda end: float(np.linalg.norm(end - grip)))
        return float(abs(np.dot(far_end - grip, axis)))

    def _slipped(self, key_pose_index: int) -> bool:
        if key_pose_index >= self._release_index:
            return False
        return self._holds_nothing()

    def _finish(self, state: ExecutionState, reason: str | None) -> ExecutionState:
        self.state = state
        self.record.reason = reason
        self.record.duration_s = self.robot.state().time_s - self._started_s
        self._holding = False
        return state

    def run_to_end(self) -> ExecutionState:
        """Starts and ticks until the end (blocking; for scripts, tests and the CLI)."""
        self.start()
        while self.tick() is ExecutionState.RUNNING:
            pass
        return self.state
