"""Running a cell through its compiled behavior tree: the one chain runner.

``executive run``, ``bench control`` (Tables 2 and 3), ``skill --after`` and the benchmark
scripts all run a chain of skills here. The cell is opened once
(:func:`executive.cell.open.open_cell`); per seed: reset the scene, bind the services (robot,
the configured scene source, the planner for planned runs), compile the tree,
``setup(services=...)``, then tick until the root ends. A seed whose scene cannot be built
(the backend's ``SceneError``, or its ``SimulationError`` while setting the scene up) raises,
or, with ``RunOptions.report_scene_failures`` (``executive run --trials``), becomes one
failed report (:func:`executive.cell.report.scene_failure_report`) and the next seed runs.
Planning ticks sleep briefly (the planner works in its thread); execution ticks
advance the simulator one control step each. A stop request (Ctrl-C or SIGTERM, or any
caller setting ``stop_event``) halts the tree between ticks: the running leaf is preempted
(an execution cancels its robot goal, a plan is abandoned and stops at its next batch), the
robot is stopped, and the report says what was interrupted. The success check is always
applied for real. The run log and the video are written to temporary files beside their
paths and renamed there when the runs end.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import py_trees
from py_trees.common import Status

from executive.backends.session import CellSession, SceneError, SimulationError
from executive.cell.open import check_supported, open_cell
from executive.cell.planning import fill_goal_errors, load_planner_parts, start_pool
from executive.cell.report import build_report, not_run_step, scene_failure_report
from executive.cell.services import CellServices
from executive.config.loading import LoadedCell
from executive.success_check import check_success
from executive.tree import keys
from executive.tree.compiler import Mode, Recovery, compile_tree
from executive.tree.records import StepRecord
from executive.tree.run_log import RunLog, TickWatcher, format_record, temporary_beside
from executive.tree.services import TreeServices
from executive.tree.skill_leaves import PlanSkill

PLAN_POLL_PERIOD_S = 0.05  # while only a planner thread works, tick at this period
VIDEO_CAMERA = "side"  # the camera ``--video`` records (the first camera if the cell has none)


@dataclass
class RunOptions:
    """How to run.

    Attributes:
        heuristic: Heuristic parameters instead of the planner.
        log_path: Write the run log (JSON lines) here.
        video_path: Write an MP4 of the side camera here.
        budget_scale: Multiplies every plan's samples.
        stop_event: Set it (from a signal handler or another thread) to preempt the run.
        recovery: ``cell`` (the cell file's retries and fallbacks) or ``none`` (the paper's
            protocol, :func:`executive.tree.compiler.compile_tree`).
        pool: A rollout pool owned by the caller (kept open); None starts the cell's own.
        wrap_services: Wraps the services the leaves get (tests inject deliberately bad
            parameters; ``bench control``'s oracle re-scores plans in the simulator).
        on_start: Called with the session and seed after each reset, before the services are
            bound and the tree runs.
        on_end: Called with the session and the report after each run, before the next reset.
        on_line: Called with each line of tick output.
        on_report: Called with each run's report (a scene failure's too).
        report_scene_failures: A seed whose scene cannot be built (``SceneError``, or
            ``SimulationError`` while the scene is set up) becomes one failed report with
            ``error: "scene: ..."`` (``on_start`` and ``on_end`` are not called for it) and
            the next seed runs; False: the error propagates and the finished reports are lost.
    """

    heuristic: bool = False
    recovery: Recovery = "cell"
    pool: Any = None
    log_path: Path | None = None
    video_path: Path | None = None
    budget_scale: float = 1.0
    stop_event: threading.Event = field(default_factory=threading.Event)
    wrap_services: Callable[[CellServices], TreeServices] | None = None
    on_start: Callable[[CellSession, int], None] = lambda session, seed: None
    on_end: Callable[[CellSession, dict[str, Any]], None] = lambda session, report: None
    on_line: Callable[[str], None] = lambda line: None
    on_report: Callable[[dict[str, Any]], None] = lambda report: None
    report_scene_failures: bool = False


def compiled_mode(options: RunOptions) -> Mode:
    """The compiler mode of these options."""
    return "heuristic" if options.heuristic else "planned"


def step_entry(record: StepRecord | None, skill: str, *, interrupted: bool) -> dict[str, Any]:
    """A step's report entry from its record (every key of the run-report contract)."""
    if record is None or record.status == "not_run":
        return not_run_step(skill)
    status = record.status
    if status == "running":
        status = "interrupted" if interrupted else "failed"
    return {
        "skill": skill,
        "params": record.params,
        "status": status,
        "attempts": record.attempts,
        "fallbacks": list(record.fallbacks),
        "plan_time_s": record.plan_time_s,
        "predicted_error_mm": record.predicted_error_mm,
        "achieved_error_mm": record.achieved_error_mm,
        "parameter_source": record.parameter_source,
        "predicted_worst_tilt_deg": record.predicted_worst_tilt_deg,
        "predicted_success": record.predicted_success,
        "ensemble_size": record.ensemble_size,
        "reason": None if status == "succeeded" else record.reason,
        "checks": record.checks,
        "robot_time_s": record.robot_time_s,
        "history": list(record.history),
    }


def run_tree_trials(
    cell: LoadedCell, seeds: list[int], options: RunOptions | None = None
) -> list[dict[str, Any]]:
    """Runs ``cell`` once per seed through its behavior tree (one opened cell, reset per seed).

    Args:
        cell: A validated, supported cell.
        seeds: Scene seeds, in order.
        options: See :class:`RunOptions`.

    Returns:
        One run report per seed that ran (an interrupted run is the last); with
        ``options.report_scene_failures``, a seed whose scene could not be built has its
        failed report in its place.

    Raises:
        executive.cell.open.UnsupportedCellError: The cell needs what this build lacks.
        executive.backends.session.SceneError, executive.backends.session.SimulationError:
            A seed's scene could not be built (only without ``options.report_scene_failures``).
    """
    options = options or RunOptions()
    check_supported(cell)
    planned = None if options.heuristic else load_planner_parts(cell)
    own_pool = options.pool is None and planned is not None
    pool = start_pool(cell) if own_pool else options.pool  # starts while the simulator loads
    log = RunLog(options.log_path) if options.log_path else None
    video = None
    reports: list[dict[str, Any]] = []
    session: CellSession | None = None
    try:
        for seed in seeds:
            if options.stop_event.is_set():
                break
            started = time.perf_counter()
            try:
                if session is None:
                    session = open_cell(cell, seed, render=options.video_path is not None)
                    if video is not None:  # a session opened again after a failed scene
                        video = (video[0], _video_camera(cell, session))
                else:
                    session.reset(seed)
            except (SceneError, SimulationError) as error:
                if not options.report_scene_failures:
                    raise
                if isinstance(error, SimulationError) and session is not None:
                    # NB: the simulator now holds the scene that failed; the next seed opens a
                    # fresh one rather than trusting a reset from it.
                    session.close()
                    session = None
                report = scene_failure_report(
                    cell.config, seed, str(error), duration_s=time.perf_counter() - started
                )
                options.on_report(report)
                reports.append(report)
                continue
            if options.video_path is not None and video is None:
                video = _open_video(cell, options.video_path, session)
            report = run_on_session(
                cell, session, seed, options, planned=planned, pool=pool, log=log, video=video
            )
            reports.append(report)
            if report["interrupted"] is not None:
                break
    finally:
        if own_pool and pool is not None:
            pool.close()
        if log is not None:
            log.close()  # renamed to its path only now (a killed run leaves no half log there)
        if video is not None:
            _close_video(video, options.video_path)
        if session is not None:
            session.close()
    return reports


def run_on_session(
    cell: LoadedCell,
    session: CellSession,
    seed: int,
    options: RunOptions,
    *,
    planned=None,
    pool=None,
    log: RunLog | None = None,
    video=None,
) -> dict[str, Any]:
    """Runs ``cell``'s tree once on an open session whose scene is ``seed``'s (the session stays
    open: ``skill --after`` goes on from the scene the tree left).

    Args:
        cell: The cell whose skills the tree compiles (a copy with fewer steps runs a prefix).
        session: The opened cell, reset to ``seed``.
        seed: The scene seed (plans derive their seeds from it).
        options: See :class:`RunOptions`.
        planned: :func:`~executive.cell.planning.load_planner_parts` of a planned run.
        pool: The rollout pool of a planned run (owned by the caller).
        log: The run log to append to.
        video: ``(writer, camera)`` of ``--video``.

    Returns:
        The run report.
    """
    options.on_start(session, seed)
    planner = None
    if planned is not None:
        from executive.cell.planning import SkillPlanner, load_ensembles
        from executive.cell.skills import CellSkills

        planner = SkillPlanner(
            cell,
            CellSkills(cell, session.robot, session.perceive),
            *planned,
            pool=pool,
            ensembles=load_ensembles(cell),
        )
    services: TreeServices = CellServices(
        cell,
        session.robot,
        session.perceive,
        monitor=session.monitor_scene,
        planner=planner,
        seed=seed,
        budget_scale=options.budget_scale,
    )
    if options.wrap_services is not None:
        services = options.wrap_services(services)
    report = _run_one(cell, session, services, planner, seed, options, log, video)
    options.on_end(session, report)
    options.on_report(report)
    return report


def _open_video(cell: LoadedCell, path: Path, session: CellSession):
    """``(writer, camera)``; the writer writes a temporary file beside ``path``
    (:func:`_close_video` renames it)."""
    from executive.tree.video import CameraVideo

    camera = _video_camera_config(cell)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = temporary_beside(path, suffix=f".tmp{path.suffix or '.mp4'}")
    os.close(handle)
    try:
        writer = CameraVideo(temporary, *camera.resolution_px)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
    return writer, _video_camera(cell, session)


def _video_camera_config(cell: LoadedCell):
    return next((c for c in cell.config.cameras if c.name == VIDEO_CAMERA), cell.config.cameras[0])


def _video_camera(cell: LoadedCell, session: CellSession):
    """The session's camera ``--video`` records."""
    return session.cameras[_video_camera_config(cell).name]


def _close_video(video, path: Path) -> None:
    """Finishes the video and renames it to ``path``."""
    writer = video[0]
    writer.close()
    os.replace(writer.path, path)


def _run_one(cell, session, services, planner, seed, options: RunOptions, log, video) -> dict[str, Any]:
    config = cell.config
    started = time.perf_counter()
    keys.clear()
    root = compile_tree(config, mode=compiled_mode(options), recovery=options.recovery)
    tree = py_trees.trees.BehaviourTree(root)
    watcher = TickWatcher(root)
    tree.visitors.append(watcher)
    tree.setup(services=services)
    emit = options.on_line
    start_record = {
        "event": "start",
        "cell": config.cell_id,
        "seed": seed,
        "mode": compiled_mode(options),
        "tree": py_trees.display.ascii_tree(root),
        "wall_clock": datetime.now(UTC).isoformat(timespec="seconds"),
    }
    if log is not None:
        log.write(start_record)
    for line in format_record(start_record):
        emit(line)
    next_frame_s = 0.0
    interrupted = None
    tick = 0
    try:
        while root.status not in (Status.SUCCESS, Status.FAILURE):
            if options.stop_event.is_set():
                interrupted = _interrupt(tree, services, tick)
                changes, written = watcher.changes()
                _publish(log, emit, tick, started, services, changes, written)
                break
            tick += 1
            tree.tick()
            changes, written = watcher.changes()
            _publish(log, emit, tick, started, services, changes, written)
            if video is not None:
                robot_time_s = services.robot_state().time_s
                if robot_time_s >= next_frame_s:
                    writer, camera = video
                    writer.add(camera.capture())
                    next_frame_s = robot_time_s + 1.0 / writer.fps
            tip = tree.tip()
            if isinstance(tip, PlanSkill) and tip.status == Status.RUNNING:
                # Nothing moves while the planner thinks: do not spin a core on empty ticks.
                options.stop_event.wait(PLAN_POLL_PERIOD_S)
            elif getattr(session, "tick_period_s", None) is not None:
                # A wall-clock arm moves whether or not it is polled: once per control period.
                options.stop_event.wait(session.tick_period_s)
    except BaseException:
        # Leaving without a stop (a second Ctrl-C, an error): no plan of this tree is wanted.
        for node in root.iterate():
            if isinstance(node, PlanSkill):
                node.abandon()
        raise
    report = _report(cell, session, planner, seed, root, started, interrupted)
    end_record = {
        "event": "end",
        "tick": tick,
        "wall_s": round(time.perf_counter() - started, 4),
        "status": root.status.name,
        "success": report["success"],
        "interrupted": interrupted,
        "operator_request": report["operator_request"],
    }
    if log is not None:
        log.write(end_record)
    for line in format_record(end_record):
        emit(line)
    tree.shutdown()
    return report


def _interrupt(tree: py_trees.trees.BehaviourTree, services: TreeServices, tick: int) -> dict[str, Any]:
    """Halts the tree between ticks: preempts the running leaf, then stops the robot."""
    tip = tree.tip()
    running = tip if tip is not None and tip.status == Status.RUNNING else None
    what = {
        "node": running.name if running is not None else None,
        "step": getattr(running, "step", None),
        "tick": tick,
    }
    tree.root.stop(Status.INVALID)
    services.stop_robot()
    return what


def _publish(log, emit, tick, started, services, changes, written) -> None:
    if not changes and not written:
        return
    record = {
        "event": "tick",
        "tick": tick,
        "wall_s": round(time.perf_counter() - started, 4),
        "robot_time_s": round(services.robot_state().time_s, 3),
        "changes": changes,
        "blackboard": written,
    }
    if log is not None:
        log.write(record)
    for line in format_record(record):
        emit(line)


def _report(cell, session: CellSession, planner, seed, root, started, interrupted) -> dict[str, Any]:
    config = cell.config
    client = py_trees.blackboard.Client(name="report")
    for key in (keys.OPERATOR_REQUEST, keys.STOP_REASON, keys.ABORT_REASON, keys.LAST_PLAN):
        keys.register(client, key, write=False)
    steps = []
    for step in config.skills:
        record_key = keys.STEP_RECORD.of(step.skill)
        keys.register(client, record_key, write=False)
        steps.append(
            step_entry(keys.read(client, record_key), step.skill, interrupted=interrupted is not None)
        )
    # NB: the success check is judged on the true scene where the backend has one.
    scene = session.ground_truth() if session.ground_truth is not None else session.perceive()
    verdict = check_success(
        scene, max_tilt_deg=config.success.max_tilt_deg, in_shelf_margin_m=config.success.in_shelf_margin_m
    )
    operator_request = keys.read(client, keys.OPERATOR_REQUEST)
    stop_reason = keys.read(client, keys.STOP_REASON)
    if operator_request is None and stop_reason is not None:
        operator_request = f"{stop_reason}; the tree stopped and the robot is holding still"
    manifest = session.manifest
    notes = session.scene_notes()
    abort_reason = keys.read(client, keys.ABORT_REASON)
    if abort_reason is not None:
        notes.append(f"aborted: {abort_reason}")
    if interrupted is not None:
        notes.append(f"interrupted at tick {interrupted['tick']} in {interrupted['node']}")
    report = build_report(
        config=config,
        seed=seed,
        duration_s=time.perf_counter() - started,
        verdict=verdict,
        kinds={entry.name: entry.kind for entry in manifest},
        roles={entry.name: entry.role for entry in manifest},
        steps=steps,
        operator_request=operator_request,
        notes=notes,
        interrupted=interrupted,
    )
    report["tree_status"] = root.status.name
    last_plan = keys.read(client, keys.LAST_PLAN)
    if planner is not None and last_plan is not None and last_plan.problem is not None:
        fill_goal_errors(report, planner, last_plan.problem, scene)
    return report
