"""The driver side of the robot protocol: serves one cell session's robot over zenoh.

:class:`RobotServer` is handed an open :class:`~executive.backends.session.CellSession` (the
robot-server command opens the cell's simulated copy through the composition root) and
answers the protocol's commands on it (:mod:`executive.backends.zenoh.protocol`):

- It is a zenoh router listening on the cell's ``backend.endpoints`` only (no multicast
  scouting). One queryable on ``P/**`` answers every key under the prefix, so an unknown verb,
  an unknown key or another protocol version gets a typed error instead of silence; a put
  under the prefix is logged and ignored (commands are queries).
- Its liveliness token ``P/v1/alive/driver`` is declared LAST, once the queryables answer,
  and withdrawn FIRST on close.
- ``reset`` with ``rebuild`` opens a new session on the seed (``reopen``), so the scene is
  bit for bit what opening the cell in process gives; without, it resets in place. A reset
  may carry the scene's ``objects`` (a stow order's item and bin contents): checked against
  the driver's own cell with :func:`executive.config.object_overrides.cell_with_objects`
  (refused ``reset_failed`` before anything changes), spawned through a new session of that
  cell; a reset without them is the cell file's own scene again.
- Commands run one at a time (a lock), each at once: ``send_goal`` acks with the goal id,
  ``poll`` reports the goal. ``lockstep`` clock: the simulator advances only inside
  ``poll`` (exactly one in-process ``SimRobot.poll()``: one control step) and ``stop`` (the
  in-process ``stop()``'s one held step), so a run is reproducible. ``realtime`` clock: a
  thread of its own advances a running goal one control step per control period of wall
  time, as a real arm moves whether or not anyone asks (slower when a step takes longer than
  its period: :attr:`RobotServer.late_steps` counts those), and ``poll`` only reads the
  goal's latest status. Between goals nothing is stepped: the arm holds where it stopped.
- One goal at a time: a second goal while one runs is refused (``goal_active``); a goal id
  this driver has accepted before is refused (``goal_id_reused``).
- A malformed or unexpected message never crashes it: it gets an error reply and a log line;
  an unexpected exception in a handler is ``internal`` (logged with its traceback).
- The state stream ``P/v1/robot/state`` carries the arm's state at
  :data:`~executive.backends.zenoh.protocol.STATE_RATE_HZ` of wall time from a thread of its
  own, in every clock mode, each publication with the next sequence number (the commands'
  publications share the count), so the executive can tell a frozen driver (no new number:
  ``robot_stalled``) from a slow simulator (the robot clock is not what advances it). It
  re-sends the last state a command read: it never touches the simulator itself.
- ``frame`` serves one PNG image of a session camera with its calibration (the cameras
  ``info`` lists), so the executive's vision works against a remote cell.
- When the executive's liveliness token vanishes (it exited, was killed, or the link broke),
  the driver stops the arm: a running goal ends CANCELED with that reason.
"""

from __future__ import annotations

import concurrent.futures
import logging
import queue
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import replace

import zenoh

from executive.backends.session import CellSession, SceneError, SimulationError
from executive.backends.zenoh.protocol import (
    ENCODING,
    PROTOCOL_VERSION,
    STATE_RATE_HZ,
    CancelRequest,
    CancelResult,
    ClearFaultRequest,
    ClearFaultResult,
    FrameRequest,
    FrameResult,
    GoalAccepted,
    InfoRequest,
    InfoResult,
    KeyLayout,
    PollRequest,
    PollResult,
    PostureGoalMessage,
    ProtocolError,
    ResetRequest,
    ResetResult,
    RobotStateMessage,
    SceneRequest,
    SceneResult,
    SendGoalRequest,
    StatePublication,
    StateRequest,
    StateResult,
    StopRequest,
    StopResult,
    camera_to_message,
    encode_frame,
    error_body,
    goal_from_message,
    manifest_to_message,
    objects_from_message,
    parse_request,
    result_body,
    robot_state_to_message,
    scene_to_message,
    status_to_message,
)
from executive.backends.zenoh.transport import session_config
from executive.config.loading import ConfigError, LoadedCell
from executive.config.object_overrides import ExactObjects, cell_with_objects
from skills.robot import GoalState, GoalStatus

log = logging.getLogger(__name__)

CLOCKS = ("lockstep", "realtime")


class OwnerThread:
    """Runs calls on the thread that owns the simulator's rendering (an OpenGL context is
    current on the thread that made it): the server's handlers run on zenoh's threads and
    hand camera captures and session (re)opening to it.

    Lifecycle: made on the owner thread; that thread runs :meth:`serve_until` until it stops;
    a call that arrives after that, or waits longer than ``timeout_s``, raises RuntimeError.
    """

    def __init__(self) -> None:
        self._ident = threading.get_ident()
        self._calls: queue.Queue = queue.Queue()
        self._serving = True

    def call(self, function: Callable[[], object], timeout_s: float = 120.0) -> object:
        if threading.get_ident() == self._ident:
            return function()
        if not self._serving:
            raise RuntimeError("the driver is shutting down")
        done = concurrent.futures.Future()
        self._calls.put((function, done))
        return done.result(timeout=timeout_s)

    def serve_until(self, stop: threading.Event, period_s: float = 0.05) -> None:
        """Runs the handed calls until ``stop`` is set; then refuses what is left."""
        while not stop.is_set():
            try:
                function, done = self._calls.get(timeout=period_s)
            except queue.Empty:
                continue
            self._run(function, done)
        self._serving = False
        while True:
            try:
                _, done = self._calls.get_nowait()
            except queue.Empty:
                return
            done.set_exception(RuntimeError("the driver is shutting down"))

    @staticmethod
    def _run(function, done: concurrent.futures.Future) -> None:
        try:
            done.set_result(function())
        except BaseException as error:  # noqa: BLE001 - handed back to the waiting handler
            done.set_exception(error)


class Refusal(Exception):
    """A command the driver answers with a typed error."""

    def __init__(self, type_: str, description: str):
        super().__init__(description)
        self.type = type_
        self.description = description


class RobotServer:
    """Serves ``session``'s robot on ``endpoints`` under ``key_prefix`` (see the module docstring).

    Args:
        session: The open cell session whose robot (and, simulated, scene) is served; the
            caller owns and closes it.
        key_prefix: The cell's ``backend.key_prefix``.
        endpoints: Where to listen (``backend.endpoints``).
        clock: ``lockstep`` or ``realtime`` (see the module docstring).
        driver: What serves the robot, for the ``info`` reply.
        control_period_s: Robot time one lockstep poll advances (``info``), if known.
        reopen: Opens a new session of a cell on a seed (``reopen(seed, cell)``; the cell is
            ``session``'s, or it with a reset's ``objects``), for ``reset`` with ``rebuild``
            or new objects; None resets in place instead (and refuses objects). A reopened
            session replaces :attr:`session` (the replaced one is closed here); the caller
            closes the last.
        multicast_scouting: Also announce the router by multicast (off: the endpoints only).
        owner: Where camera captures and reopening run (the thread that opened the session,
            serving :meth:`OwnerThread.serve_until`); None runs them on the handler's thread.
    """

    def __init__(
        self,
        session: CellSession,
        *,
        key_prefix: str,
        endpoints: Sequence[str],
        clock: str = "lockstep",
        driver: str = "simulated driver",
        control_period_s: float | None = None,
        reopen: Callable[[int, LoadedCell], CellSession] | None = None,
        owner: OwnerThread | None = None,
        multicast_scouting: bool = False,
    ):
        if clock not in CLOCKS:
            raise ValueError(f"clock {clock!r} is not implemented yet (only {', '.join(CLOCKS)})")
        self.session = session
        self._cell = session.cell  # the driver's own cell: a reset's objects replace its objects
        self._objects: ExactObjects | None = None  # the current scene's objects; None: the cell's own
        self.layout = KeyLayout(key_prefix)
        self.endpoints = tuple(endpoints)
        self.clock = clock
        self.driver = driver
        self.control_period_s = control_period_s
        self._reopen = reopen
        self._owner = owner
        self.multicast_scouting = multicast_scouting
        self._lock = threading.Lock()
        self._accepted_goal_ids: set[str] = set()
        self._goal_id: str | None = None  # the executive's id of the robot's current goal
        self._running = False
        self._fresh = True  # the physics has not moved since the scene was set up
        self._sequence = 0
        self._closing = False
        self._zenoh: zenoh.Session | None = None
        self._entities: list = []
        self._publisher: zenoh.Publisher | None = None
        self._token = None
        self.handled = 0  # commands answered (results and errors), for tests and logs
        self._publish_lock = threading.Lock()  # the sequence number and the publisher
        self._last_state: RobotStateMessage | None = None
        self._heartbeat: threading.Thread | None = None
        self._stop_reason: str | None = None  # why the driver itself stopped the current goal
        self._status = None  # realtime: the current goal's latest status (skills.robot.GoalStatus)
        self._advance: threading.Thread | None = None
        self.late_steps = 0  # realtime: control steps that started a period or more late

    # -- lifecycle -------------------------------------------------------------------------

    def start(self) -> None:
        """Listens, declares the queryable, the put watch, the state publisher, then (last)
        the liveliness token.

        Raises:
            zenoh.ZError: The endpoints cannot be listened on (e.g. the port is taken).
        """
        self._zenoh = zenoh.open(
            session_config("router", listen=self.endpoints, multicast_scouting=self.multicast_scouting)
        )
        try:
            self._entities.append(self._zenoh.declare_queryable(self.layout.everything, self._on_query))
            self._entities.append(
                self._zenoh.declare_subscriber(
                    self.layout.everything, self._on_put, allowed_origin=zenoh.Locality.REMOTE
                )
            )
            self._entities.append(
                self._zenoh.liveliness().declare_subscriber(self.layout.executive_alive, self._on_executive)
            )
            self._publisher = self._zenoh.declare_publisher(self.layout.state, encoding=ENCODING)
            self._entities.append(self._publisher)
            with self._lock:
                self._publish(self._robot())
            self._heartbeat = threading.Thread(target=self._beat, name="robot-state-stream", daemon=True)
            self._heartbeat.start()
            if self.clock == "realtime":
                if not self.control_period_s:
                    raise ValueError("the realtime clock needs control_period_s")
                self._advance = threading.Thread(target=self._run_clock, name="robot-clock", daemon=True)
                self._advance.start()
            self._token = self._zenoh.liveliness().declare_token(self.layout.driver_alive)  # LAST
        except BaseException:
            self._zenoh.close()
            self._zenoh = None
            raise

    def close(self) -> None:
        """Withdraws the liveliness token first, waits for a command in progress, closes
        zenoh (idempotent). The cell session stays open (its owner closes it)."""
        if self._zenoh is None:
            return
        if self._token is not None:
            self._token.undeclare()
            self._token = None
        with self._lock:
            self._closing = True
        for thread in (self._heartbeat, self._advance):
            if thread is not None:
                thread.join(timeout=5)
        self._heartbeat = self._advance = None
        with self._publish_lock:
            self._publisher = None
        for entity in reversed(self._entities):
            try:
                entity.undeclare()
            except zenoh.ZError:
                pass
        self._entities.clear()
        self._zenoh.close()
        self._zenoh = None

    def __enter__(self) -> RobotServer:
        self.start()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # -- zenoh callbacks (never raise: zenoh would print and swallow it) -------------------

    def _on_query(self, query: zenoh.Query) -> None:
        with query:
            key = str(query.key_expr)
            try:
                body = self._answer(key, None if query.payload is None else query.payload.to_bytes())
            except Refusal as refusal:
                log.warning("refused %s: %s: %s", key, refusal.type, refusal.description)
                self._reply(query, error_body(refusal.type, refusal.description), ok=False)
                return
            except Exception as error:  # noqa: BLE001 - reported to the caller, logged, served on
                log.exception("internal error answering %s", key)
                self._reply(
                    query, error_body("internal", f"{key}: {type(error).__name__}: {error}"), ok=False
                )
                return
            self._reply(query, body, ok=True)

    def _reply(self, query: zenoh.Query, body: str, *, ok: bool) -> None:
        self.handled += 1
        try:
            if ok:
                query.reply(query.key_expr, body, encoding=ENCODING)
            else:
                query.reply_err(body, encoding=ENCODING)
        except Exception as error:  # noqa: BLE001 - e.g. the caller timed out and left
            log.warning("could not reply on %s: %s", query.key_expr, error)

    def _on_put(self, sample: zenoh.Sample) -> None:
        log.warning(
            "ignored a %s on %s: commands are queries (get) on %s",
            "delete" if sample.kind == zenoh.SampleKind.DELETE else "put",
            sample.key_expr,
            self.layout.command("<verb>"),
        )

    def _on_executive(self, sample: zenoh.Sample) -> None:
        gone = sample.kind == zenoh.SampleKind.DELETE
        log.info("executive %s (%s)", "gone" if gone else "connected", sample.key_expr)
        if not gone:
            return
        try:
            with self._lock:
                if self._closing or not self._running:
                    return
                robot = self._robot()
                robot.stop()
                self._running = False
                self._fresh = False
                self._stop_reason = (
                    f"stopped by the driver: the executive's liveliness token {sample.key_expr} vanished"
                )
                self._publish(robot)
            log.warning("executive gone: the arm was stopped (goal %s canceled)", self._goal_id)
        except Exception:  # noqa: BLE001 - a callback must not raise (zenoh would swallow it)
            log.exception("could not stop the arm after the executive left")

    def _run_clock(self) -> None:
        """The realtime clock: one control step of a running goal per control period."""
        period_s = float(self.control_period_s)
        next_s = time.monotonic()
        while not self._closing:
            next_s += period_s
            delay_s = next_s - time.monotonic()
            if delay_s > 0:
                time.sleep(delay_s)
            elif delay_s < -period_s:  # behind by a period or more: run on from now
                self.late_steps += 1
                next_s = time.monotonic()
            with self._lock:
                if self._closing or not self._running:
                    continue
                try:
                    robot = self._robot()
                    self._status = robot.poll()
                    if self._status.state is not GoalState.RUNNING:
                        self._running = False
                    self._publish(robot)
                except Exception:  # noqa: BLE001 - the thread must go on (the goal fails below)
                    log.exception("the realtime clock's control step failed")
                    self._running = False

    def _beat(self) -> None:
        """The state stream's own clock: re-publishes the last state, wall time."""
        period_s = 1.0 / STATE_RATE_HZ
        next_s = time.monotonic()
        while not self._closing:
            next_s += period_s
            time.sleep(max(0.0, next_s - time.monotonic()))
            if self._last_state is not None:
                self._send_state(self._last_state)

    # -- commands --------------------------------------------------------------------------

    def _answer(self, key: str, payload: bytes | None) -> str:
        """The JSON result of the query on ``key``; raises :class:`Refusal` for an error reply."""
        kind, what = self.layout.route(key)
        if kind != "verb":
            raise Refusal(kind, what)
        try:
            request = parse_request(what, payload)
        except ProtocolError as error:
            raise Refusal(error.type, error.description) from None
        with self._lock:
            if self._closing:
                raise Refusal("internal", "the driver is shutting down")
            result = getattr(self, f"_do_{what}")(request)
        return result_body(result)

    def _robot(self):
        return self.session.robot  # read again each time: a reset replaces it

    def _do_send_goal(self, request: SendGoalRequest) -> GoalAccepted:
        if request.goal_id in self._accepted_goal_ids:
            raise Refusal(
                "goal_id_reused",
                f"goal id {request.goal_id!r} was already used on this driver; every goal needs a new id",
            )
        if self._running:
            raise Refusal(
                "goal_active",
                f"goal {self._goal_id!r} is still running; cancel it first (one goal at a time)",
            )
        robot = self._robot()
        fault = robot.state().fault
        if fault is not None:
            raise Refusal("robot_fault", f"robot fault: {fault}; clear_fault first")
        if isinstance(request.goal, PostureGoalMessage):
            joints = len(robot.home_posture_rad)
            if len(request.goal.joint_positions_rad) != joints:
                raise Refusal(
                    "invalid_goal",
                    f"goal.joint_positions_rad: this arm has {joints} joints, got {len(request.goal.joint_positions_rad)}",
                )
        try:
            robot.send_goal(goal_from_message(request.goal))
        except RuntimeError as error:
            raise Refusal("goal_active", str(error)) from None
        self._accepted_goal_ids.add(request.goal_id)
        self._goal_id = request.goal_id
        self._stop_reason = None
        self._status = GoalStatus(
            goal_id=request.goal_id, state=GoalState.RUNNING, key_pose_index=0, elapsed_s=0.0
        )
        self._running = True
        self._fresh = False
        return GoalAccepted(goal_id=request.goal_id, accepted=True)

    def _do_poll(self, request: PollRequest) -> PollResult:
        if self._goal_id is None:
            raise Refusal(
                "unknown_goal", f"poll {request.goal_id!r}: no goal has been sent since the scene was set up"
            )
        if request.goal_id != self._goal_id:
            raise Refusal("unknown_goal", f"poll {request.goal_id!r}: the current goal is {self._goal_id!r}")
        robot = self._robot()
        if self.clock == "realtime" and self._running:
            status = self._status  # the clock thread steps; a poll only reads
        else:
            status = robot.poll()  # lockstep: one control step; an ended goal: its status
        if status.state is not GoalState.RUNNING:
            self._running = False
        if self._stop_reason is not None and status.state is GoalState.CANCELED:
            status = replace(status, reason=self._stop_reason)
        state = self._publish(robot)
        return PollResult(status=status_to_message(status, self._goal_id), robot=state)

    def _do_cancel(self, request: CancelRequest) -> CancelResult:
        robot = self._robot()
        robot.cancel()
        self._running = False
        state = robot_state_to_message(robot.state())
        if self._goal_id is None:
            return CancelResult(status=None, robot=state)
        # Not running any more after cancel: poll() only reads the status (no step).
        return CancelResult(status=status_to_message(robot.poll(), self._goal_id), robot=state)

    def _do_stop(self, request: StopRequest) -> StopResult:
        robot = self._robot()
        robot.stop()
        self._running = False
        self._fresh = False  # stop holds the arm for a control step: the physics moved
        return StopResult(robot=self._publish(robot))

    def _do_clear_fault(self, request: ClearFaultRequest) -> ClearFaultResult:
        robot = self._robot()
        robot.clear_fault()
        return ClearFaultResult(robot=robot_state_to_message(robot.state()))

    def _do_state(self, request: StateRequest) -> StateResult:
        return StateResult(robot=robot_state_to_message(self._robot().state()), sequence=self._sequence)

    def _do_reset(self, request: ResetRequest) -> ResetResult:
        if self.session.ground_truth is None:
            raise Refusal("not_simulated", "reset needs a simulated driver (a real arm cannot set up scenes)")
        objects = None if request.objects is None else objects_from_message(request.objects)
        cell = self._cell_with(objects)  # checked before anything changes
        new_objects = objects != self._objects  # other boxes: a new simulator
        if new_objects and self._reopen is None:
            raise Refusal("reset_failed", "objects: this driver cannot rebuild its scene with other objects")
        rebuilt = (request.rebuild or new_objects) and self._reopen is not None
        try:
            if rebuilt:
                replaced, self.session = (
                    self.session,
                    self._on_owner(lambda: self._reopen(request.seed, cell)),
                )
                self._objects = objects
                self._on_owner(replaced.close)
            else:
                self.session.reset(request.seed)
        except (SceneError, SimulationError) as error:
            raise Refusal("reset_failed", f"seed {request.seed}: {error}") from None
        self._goal_id, self._running, self._fresh = None, False, True
        robot = self._robot()
        self._publish(robot)
        return ResetResult(
            seed=self.session.seed,
            rebuilt=rebuilt,
            manifest=manifest_to_message(self.session.manifest),
            home_posture_rad=tuple(float(v) for v in robot.home_posture_rad),
            robot=robot_state_to_message(robot.state()),
            notes=tuple(self.session.scene_notes()),
        )

    def _cell_with(self, objects: ExactObjects | None) -> LoadedCell:
        """The driver's cell with ``objects`` (its own: None), or :class:`Refusal` naming why not."""
        if objects is None:
            return self._cell
        try:
            return cell_with_objects(self._cell, item=objects.item, shelf_objects=objects.shelf_objects)
        except ConfigError as error:
            raise Refusal("reset_failed", f"objects: {'; '.join(error.problems)}"[:1000]) from None

    def _do_scene(self, request: SceneRequest) -> SceneResult:
        if self.session.ground_truth is None:
            raise Refusal("not_simulated", "scene is the simulator's ground truth; this driver has none")
        return SceneResult(
            ground_truth=True, source="simulator", scene=scene_to_message(self.session.ground_truth())
        )

    def _do_frame(self, request: FrameRequest) -> FrameResult:
        cameras = self.session.cameras
        if request.camera not in cameras:
            served = ", ".join(sorted(cameras)) or "none (the driver renders no cameras)"
            raise Refusal(
                "unknown_camera", f"frame: no camera {request.camera!r}; this driver serves {served}"
            )
        camera = cameras[request.camera]
        try:
            image = self._on_owner(camera.capture)
        except Exception as error:  # noqa: BLE001 - any camera failure is the caller's answer
            raise Refusal("camera_failed", f"frame: camera {request.camera!r}: {error}") from None
        return FrameResult(
            camera=camera_to_message(request.camera, camera.model),
            encoding="png",
            image_base64=encode_frame(image),
            robot_time_s=max(0.0, float(self._robot().state().time_s)),
        )

    def _on_owner(self, function: Callable[[], object]) -> object:
        return function() if self._owner is None else self._owner.call(function)

    def _do_info(self, request: InfoRequest) -> InfoResult:
        robot = self._robot()
        simulated = self.session.ground_truth is not None
        return InfoResult(
            protocol=PROTOCOL_VERSION,
            driver=self.driver,
            simulated=simulated,
            clock=self.clock,
            cell_id=self.session.cell.config.cell_id,
            seed=self.session.seed if simulated else None,
            fresh=self._fresh and self._objects is None,  # the cell file's scene of seed, unmoved
            control_period_s=self.control_period_s,
            home_posture_rad=tuple(float(v) for v in robot.home_posture_rad),
            manifest=manifest_to_message(self.session.manifest),
            robot=robot_state_to_message(robot.state()),
            notes=tuple(self.session.scene_notes()),
            cameras=tuple(
                camera_to_message(name, camera.model) for name, camera in self.session.cameras.items()
            ),
        )

    def _publish(self, robot) -> RobotStateMessage:
        """Publishes the arm's state (read now) under the next sequence number; returns it."""
        state = robot_state_to_message(robot.state())
        self._last_state = state
        self._send_state(state)
        return state

    def _send_state(self, state: RobotStateMessage) -> None:
        with self._publish_lock:
            self._sequence += 1
            if self._publisher is None:
                return
            message = StatePublication(protocol=PROTOCOL_VERSION, sequence=self._sequence, robot=state)
            try:
                self._publisher.put(message.model_dump_json())
            except zenoh.ZError as error:
                log.warning("could not publish the robot state: %s", error)
