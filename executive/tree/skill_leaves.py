"""The leaves of one skill attempt: PerceiveScene -> PlanSkill -> ExecuteSkill -> VerifySkill.

None of them blocks a tick. Planning runs in a worker thread that ``initialise`` starts and
``update`` polls (``terminate`` on preemption sets the thread's stop flag: the plan stops at
its next batch, :class:`PlanThread`); execution sends its goal in ``initialise``, polls the robot once per
``update`` and cancels the goal in ``terminate`` when preempted (new status INVALID).
"""

from __future__ import annotations

import threading
import time
from concurrent.futures import Future
from typing import Any

from py_trees.common import Status

from executive.tree import keys
from executive.tree.leaf import CellLeaf
from executive.tree.records import ExecutionResult, PlannedParameters, SkillRequest, Verification
from skills.execution import ExecutionState
from skills.parameter_spaces import ParameterError
from skills.primitive import PrimitiveLimits
from skills.registry import primitive

PLAN_SEED_STRIDE = 1000  # attempt k of a step plans with seed run_seed + k * this


class PlanThread(threading.Thread):
    """A planning thread with a stop flag: ``stop_event`` (a :class:`threading.Event`), set
    when its plan is abandoned.

    A planner running in it checks the flag between batches and stops
    (:func:`models.planning.planner.plan` reads ``threading.current_thread().stop_event``
    when it is given no ``stop`` of its own): the tree needs no import of the planner, nor
    the planner of the tree.
    """

    def __init__(self, target, name: str, stop_event: threading.Event):
        super().__init__(target=target, name=name, daemon=True)
        self.stop_event = stop_event


_PLAN_THREADS: set[threading.Thread] = set()


def stop_abandoned_plans() -> int:
    """Sets the stop flag of every planning thread still running; returns how many.

    Call when no plan's result is wanted any more (the runs are over): each stops at its
    next batch.
    """
    alive = [thread for thread in _PLAN_THREADS if thread.is_alive()]
    for thread in alive:
        stop_event = getattr(thread, "stop_event", None)
        if stop_event is not None:
            stop_event.set()
    return len(alive)


def wait_for_abandoned_plans(timeout_s: float = 120.0) -> int:
    """Stops and joins planning threads still running (abandoned plans); returns how many were
    waited for.

    Call before the process exits: a daemon thread still inside torch when the interpreter
    shuts down aborts the process ("terminate called without an active exception", exit
    134) after the report was written. A plan stops at its next batch once its stop flag is
    set (:func:`stop_abandoned_plans`), so this returns within about one batch; a function
    that ignores the flag ends by its own time limit (or ``timeout_s``).
    """
    stop_abandoned_plans()
    alive = [thread for thread in _PLAN_THREADS if thread.is_alive()]
    deadline = time.monotonic() + timeout_s
    for thread in alive:
        thread.join(max(0.0, deadline - time.monotonic()))
    _PLAN_THREADS.difference_update([thread for thread in _PLAN_THREADS if not thread.is_alive()])
    return len(alive)


def start_in_thread(function, *args: Any, name: str, stop_event: threading.Event | None = None) -> Future:
    """Runs ``function(*args)`` in a daemon :class:`PlanThread`; its result arrives in the
    returned future.

    ``stop_event``: the thread's stop flag (a new one if None); set it to abandon the plan.
    NB: a daemon thread, not a ThreadPoolExecutor: a pool's worker would hold up the
    interpreter's exit until it finished. The abandoned result is dropped.
    """
    future: Future = Future()

    def work() -> None:
        if not future.set_running_or_notify_cancel():
            return
        try:
            future.set_result(function(*args))
        except BaseException as error:  # noqa: BLE001 - handed to the leaf, which fails
            future.set_exception(error)

    thread = PlanThread(work, name, stop_event or threading.Event())
    _PLAN_THREADS.add(thread)
    thread.start()
    return future


class PerceiveScene(CellLeaf):
    """Writes the current scene (ground truth in sim, vision later) to ``/cell/scene``.

    Args:
        name: Node name.
        step: The configured step it belongs to.
    """

    def __init__(self, name: str, step: str):
        super().__init__(name, step, writes=(keys.SCENE,))

    def update(self) -> Status:
        """Called every tick while selected; perceives once (fast). Never moves the robot."""
        try:
            scene = self.services.perceive()
        except Exception as error:  # noqa: BLE001 - a perception failure fails the attempt
            self.feedback_message = f"perception failed: {error}"
            return Status.FAILURE
        self.write(keys.SCENE, scene)
        self.feedback_message = (
            f"{sum(1 for obj in scene.objects if obj.dynamic)} objects at t={scene.time_s:.2f} s"
        )
        return Status.SUCCESS


class PlanSkill(CellLeaf):
    """Chooses parameters for the next execution: the planner (in a thread) or the heuristic.

    Writes ``/steps/<step>/parameters``; planner results also go to ``/cell/last_plan``.

    Args:
        name: Node name.
        step: The configured step it belongs to.
        request: What to plan (skill, source, bounds, budget).
    """

    def __init__(self, name: str, step: str, request: SkillRequest):
        super().__init__(
            name,
            step,
            reads=(keys.SCENE,),
            writes=(keys.STEP_PARAMETERS.of(step), keys.LAST_PLAN),
        )
        self.request = request
        self._future: Future | None = None
        self._stop: threading.Event | None = None
        self._started_s = 0.0

    def initialise(self) -> None:
        """Called when the leaf starts (each attempt): starts planning in a worker thread.

        Must never wait for the plan. Heuristic parameters are computed in ``update``.
        """
        self._future = None
        self._started_s = time.monotonic()
        if self.request.source == "planner":
            scene = self.read(keys.SCENE)
            # A different seed per attempt: a re-plan must not repeat the plan that failed.
            seed = self.services.seed + PLAN_SEED_STRIDE * max(0, self.record().attempts - 1)
            self._stop = threading.Event()
            self._future = start_in_thread(
                self.services.plan,
                self.request,
                scene,
                seed,
                name=f"plan {self.request.skill}",
                stop_event=self._stop,
            )

    def update(self) -> Status:
        """Called every tick: RUNNING while the planner works, then SUCCESS or FAILURE."""
        if self.request.source == "heuristic":
            try:
                planned = self.services.heuristic(self.request, self.read(keys.SCENE))
            except Exception as error:  # noqa: BLE001
                return self._fail(f"heuristic failed: {error}")
            return self._succeed(planned)
        assert self._future is not None
        if not self._future.done():
            self.feedback_message = f"planning ({time.monotonic() - self._started_s:.1f} s)"
            return Status.RUNNING
        error = self._future.exception()
        if error is not None:
            return self._fail(f"planning failed: {type(error).__name__}: {error}")
        return self._succeed(self._future.result())

    def terminate(self, new_status: Status) -> None:
        """Called when the leaf ends or is preempted: abandons an unfinished plan (sets its
        stop flag: the planner stops at its next batch).

        Must never wait for the planning thread.
        """
        if new_status == Status.INVALID and self._future is not None and not self._future.done():
            if self._stop is not None:
                self._stop.set()
            self._future.cancel()
            self.feedback_message = "planning abandoned (preempted)"
        self._future, self._stop = None, None

    def abandon(self) -> None:
        """Sets the stop flag of an unfinished plan (the tree is left without preempting this
        leaf, e.g. on an error); the plan stops at its next batch. Never waits."""
        if self._stop is not None and self._future is not None and not self._future.done():
            self._stop.set()

    def _succeed(self, planned: PlannedParameters) -> Status:
        self.write(keys.STEP_PARAMETERS.of(self.step), planned)
        if planned.source == "planner":
            self.write(keys.LAST_PLAN, planned)
        if planned.skill == self.step:
            self.update_record(
                params={name: round(value, 5) for name, value in planned.parameters.items()},
                plan_time_s=None if planned.plan_time_s is None else round(planned.plan_time_s, 3),
                predicted_error_mm=None
                if planned.predicted_error_mm is None
                else round(planned.predicted_error_mm, 2),
                parameter_source=planned.source
                if not planned.kept_prior
                else "planner (kept the heuristic prior"
                + (", vetoed by the second opinion)" if planned.vetoed else ")"),
                predicted_worst_tilt_deg=None
                if planned.predicted_worst_tilt_deg is None
                else round(planned.predicted_worst_tilt_deg, 2),
                predicted_success=planned.predicted_success,
                ensemble_size=planned.ensemble_size,
            )
        self.feedback_message = planned.summary()
        return Status.SUCCESS

    def _fail(self, reason: str) -> Status:
        self.feedback_message = reason
        self.update_record(reason=reason)
        self.note_history(f"{self.name}: {reason}")
        return Status.FAILURE


class ExecuteSkill(CellLeaf):
    """Runs the planned parameters on the robot: goal in ``initialise``, poll per tick.

    Fails on the execution's own failure and on T_skl (``max_duration_s``, judged on the robot
    clock only); writes ``/steps/<step>/execution``.

    Args:
        name: Node name.
        step: The configured step it belongs to.
        request: The skill and its T_skl.
    """

    def __init__(self, name: str, step: str, request: SkillRequest):
        super().__init__(
            name, step, reads=(keys.STEP_PARAMETERS.of(step),), writes=(keys.STEP_EXECUTION.of(step),)
        )
        self.request = request
        self._execution = None
        self._start_error: str | None = None

    def initialise(self) -> None:
        """Called when the leaf starts: builds the execution and sends the first goal.

        Must never wait for the motion. A start that fails (bad parameters, a faulted
        robot) is reported by the first ``update``.
        """
        self._execution, self._start_error, self._before = None, None, None
        planned: PlannedParameters | None = self.read(keys.STEP_PARAMETERS.of(self.step))
        if planned is None or planned.skill != self.request.skill:
            self._start_error = f"no {self.request.skill} parameters on the blackboard"
            return
        try:
            self._before = self.services.perceive()
            self._execution = self.services.execution(self.request, planned.parameters)
            self._robot_start_s = self.services.robot_state().time_s
            self._execution.start()
        except (ParameterError, RuntimeError, ValueError) as error:
            self._execution = None
            self._start_error = f"could not start: {error}"

    def update(self) -> Status:
        """Called every tick: polls the robot once (the sim advances one control step)."""
        if self._start_error is not None:
            return self._finish("failed", self._start_error, 0.0)
        try:
            state = self._execution.tick()
        except (RuntimeError, ValueError) as error:  # e.g. vision lost an object while looking
            self._execution.cancel()
            return self._finish("failed", f"{self.request.skill}: {error}", 0.0)
        robot_elapsed_s = self.services.robot_state().time_s - self._robot_start_s
        if state is ExecutionState.RUNNING and self._execution.settling:
            # The motion is done; SkillExecution bounds the wait (SETTLE_MAX_S, T_skl).
            self.feedback_message = f"{robot_elapsed_s:.1f} s, settling"
            return Status.RUNNING
        if state is ExecutionState.RUNNING:
            # NB: T_skl is judged on the robot's own clock only. A loaded machine slows the
            # simulator's wall time, never its robot time; a driver that stops answering is
            # the robot backend's to detect (it fails the poll), not a wall-clock guess here.
            if robot_elapsed_s > self.request.max_duration_s:
                self._execution.cancel()
                self.services.stop_robot()
                reason = f"timed out: {robot_elapsed_s:.1f} s robot time > max_duration_s {self.request.max_duration_s:g} s"
                return self._finish("timed_out", reason, robot_elapsed_s)
            reached = self._execution.record.reached
            self.feedback_message = f"{robot_elapsed_s:.1f} s" + (
                f", reached '{reached[-1][0]}'" if reached else ""
            )
            return Status.RUNNING
        if state is ExecutionState.FAILED and robot_elapsed_s > self.request.max_duration_s:
            # The execution itself cancels its goal at T_skl (it checks after each poll).
            reason = f"timed out: {robot_elapsed_s:.1f} s robot time > max_duration_s {self.request.max_duration_s:g} s"
            return self._finish("timed_out", reason, robot_elapsed_s)
        outcome = {ExecutionState.SUCCEEDED: "succeeded", ExecutionState.CANCELED: "canceled"}.get(
            state, "failed"
        )
        return self._finish(outcome, self._execution.record.reason, robot_elapsed_s)

    def terminate(self, new_status: Status) -> None:
        """Called when the leaf ends or is preempted: a preempted leaf cancels its goal.

        Must never wait for the robot.
        """
        if new_status == Status.INVALID and self._execution is not None:
            if self._execution.state is ExecutionState.RUNNING:
                self._execution.cancel()
                self.feedback_message = "preempted: robot goal canceled"
                self.update_record(reason=f"interrupted during {self.name}")
        self._execution = None

    def _finish(self, outcome: str, reason: str | None, robot_time_s: float) -> Status:
        try:
            after = self.services.perceive()
        except Exception as error:  # noqa: BLE001 - e.g. vision lost an object: the step fails
            after = self.services.monitor_scene()  # the record still needs a scene
            if outcome == "succeeded":
                outcome, reason = "failed", f"perception after the skill failed: {error}"
        hang = None if self._execution is None else self._execution.record.hang_length_m
        result = ExecutionResult(
            skill=self.request.skill,
            outcome=outcome,
            reason=reason,
            robot_time_s=robot_time_s,
            before=self._before,
            after=after,
            hang_length_m=hang,
        )
        self.write(keys.STEP_EXECUTION.of(self.step), result)
        if self.request.skill == self.step:
            self.update_record(robot_time_s=round(robot_time_s, 3))
        self.feedback_message = result.summary()
        if outcome == "succeeded":
            return Status.SUCCESS
        self.update_record(reason=f"{self.request.skill}: {reason}")
        self.note_history(f"{self.name}: {result.summary()}")
        return Status.FAILURE


class VerifySkill(CellLeaf):
    """Checks that the skill did what it was for, against the cell's thresholds.

    The skill's primitive measures (``Primitive.checks``, through the services) and judges
    (``Primitive.verify``), e.g. sweep: every shelf object within ``max_tilt_deg`` of upright
    and inside the shelf (the cell success check's part for them; an object leaning over a
    wall top is not inside); push: the item overhangs the table edge enough to grasp;
    transport: the item inside the shelf (within ``in_shelf_margin_m``), within
    ``max_tilt_deg`` of upright and released. Writes ``/steps/<step>/verification``; for the
    step's own skill a pass marks the step succeeded.

    Args:
        name: Node name.
        step: The configured step it belongs to.
        skill: The skill to verify.
        limits: The cell's thresholds (``CellConfig.primitive_limits``).
        gate: A failed check fails the leaf (the cell's recovery takes over). False (the
            paper's protocol): the failure is recorded (the step counts as failed) and the
            chain goes on.
    """

    def __init__(self, name: str, step: str, skill: str, limits: PrimitiveLimits, *, gate: bool = True):
        super().__init__(
            name,
            step,
            reads=(keys.STEP_EXECUTION.of(step), keys.STEP_PARAMETERS.of(step)),
            writes=(keys.STEP_VERIFICATION.of(step),),
        )
        self.skill = skill
        self.limits = limits
        self.gate = gate

    def update(self) -> Status:
        """Called once per attempt after a successful execution; measures (fast)."""
        execution: ExecutionResult | None = self.read(keys.STEP_EXECUTION.of(self.step))
        if execution is None or execution.skill != self.skill or execution.after is None:
            self.feedback_message = f"no {self.skill} execution to verify"
            return Status.FAILURE
        checks = self.services.checks(self.skill, execution.before, execution.after)
        passed, text = self._judge(checks, execution)
        planned: PlannedParameters | None = self.read(keys.STEP_PARAMETERS.of(self.step))
        achieved = None
        if planned is not None and planned.skill == self.skill:
            achieved = self.services.achieved_error_mm(planned, execution.after)
        verification = Verification(
            skill=self.skill,
            passed=passed,
            checks=checks,
            summary_text=text,
            achieved_error_mm=None if achieved is None else round(achieved, 2),
        )
        self.write(keys.STEP_VERIFICATION.of(self.step), verification)
        self.feedback_message = verification.summary()
        if self.skill == self.step:
            self.update_record(checks=checks, achieved_error_mm=verification.achieved_error_mm)
        if not passed:
            self.update_record(reason=f"{self.skill} verification failed: {text}")
            self.note_history(f"{self.name}: {verification.summary()}")
            if self.gate:
                return Status.FAILURE
            if self.skill == self.step:
                self.update_record(status="failed")
            return Status.SUCCESS
        if self.skill == self.step:
            self.update_record(status="succeeded", reason=None)
            self.note_history(f"{self.name}: {verification.summary()}")
        return Status.SUCCESS

    def _judge(self, checks: dict[str, Any], execution: ExecutionResult) -> tuple[bool, str]:
        return primitive(self.skill).verify(checks, self.limits)
