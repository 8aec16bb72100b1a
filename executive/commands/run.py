"""``executive run``: run a cell's behavior tree in simulation and report the outcome."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path
from typing import Any

from executive.commands.common import (
    EXIT_BAD_INPUT,
    EXIT_SIGINT,
    EXIT_SIGTERM,
    EXIT_SUCCESS,
    EXIT_TASK_FAILED,
    SEED_LIMIT,
    Output,
    claim_outputs,
    exit_code_of_signal,
    exit_now_if_the_command,
    non_negative_int,
    positive_int,
    print_problems,
)
from executive.config.loading import ConfigError, load_cell

logger = logging.getLogger(__name__)


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("run", help="run a cell and report the outcome")
    parser.add_argument("cell", type=Path, metavar="CELL.yaml")
    parser.add_argument("--seed", type=non_negative_int, help="scene seed (default: the cell's seed)")
    parser.add_argument(
        "--trials", type=positive_int, help="run seeds SEED..SEED+N-1 and report the success rate"
    )
    parser.add_argument("--report", type=Path, help="write the run report as JSON")
    parser.add_argument("--heuristic", action="store_true", help="run the skills with heuristic parameters")
    parser.add_argument(
        "--log", type=Path, metavar="PATH", help="write the run log (JSON lines) for executive replay"
    )
    parser.add_argument("--video", type=Path, metavar="PATH", help="write an MP4 of the side camera")
    parser.set_defaults(handler=run)


def _object_table(report: dict[str, Any]) -> str:
    header = f"  {'object':<8} {'kind':<16} {'in shelf':>8} {'tilt deg':>9} {'goal mm':>8}  position m"
    rows = [header]
    for obj in report["objects"]:
        position = ", ".join(f"{v:+.3f}" for v in obj["position_m"])
        goal = "-" if obj["goal_error_mm"] is None else f"{obj['goal_error_mm']:.1f}"
        rows.append(
            f"  {obj['name']:<8} {obj['kind']:<16} {('yes' if obj['in_shelf'] else 'no'):>8} {obj['tilt_deg']:>9.1f} {goal:>8}  ({position})"
        )
    return "\n".join(rows)


def _step_table(report: dict[str, Any]) -> str:
    rows = [f"  {'step':<10} {'status':<11} {'attempts':>8}  fallbacks / parameters"]
    for step in report["steps"]:
        params = ", ".join(f"{k}={v:g}" for k, v in (step["params"] or {}).items())
        fallbacks = f"fallbacks {step['fallbacks']}; " if step["fallbacks"] else ""
        rows.append(f"  {step['skill']:<10} {step['status']:<11} {step['attempts']:>8}  {fallbacks}{params}")
    return "\n".join(rows)


def run(args: argparse.Namespace) -> int:
    """``executive run``: outputs claimed first (exit 2 before any work), then the run.

    Stopped by SIGINT or SIGTERM: 130 or 143, once the report and the log are written.
    """
    try:
        claim = claim_outputs(
            Output("--report", args.report), Output("--log", args.log), Output("--video", args.video)
        )
        if claim is None:
            return EXIT_BAD_INPUT
        with claim:
            code = _run(args)
    except KeyboardInterrupt:  # before the handlers are in place, or while the locks go
        print("interrupted", file=sys.stderr)
        code = EXIT_SIGINT
    if code in (EXIT_SIGINT, EXIT_SIGTERM):
        exit_now_if_the_command(code)
    return code


def _run(args: argparse.Namespace) -> int:
    import signal
    import threading

    stop_event = threading.Event()
    stop_signals: list[int] = []  # the signals received, in order

    def request_stop(signum, frame) -> None:
        stop_signals.append(signum)
        if stop_event.is_set():
            raise KeyboardInterrupt  # a second Ctrl-C (or SIGTERM): stop at once
        name = "Ctrl-C" if signum == signal.SIGINT else signal.Signals(signum).name
        logger.warning(
            "interrupt (%s): halting the tree after this tick (Ctrl-C again to quit at once)", name
        )
        stop_event.set()

    # SIGTERM (a supervisor's stop) as Ctrl-C: the tree halts, the robot goal is cancelled,
    # the report and the log are written, and the exit code says which signal (130, 143).
    previous = {signum: signal.signal(signum, request_stop) for signum in (signal.SIGINT, signal.SIGTERM)}
    try:
        code = _run_until_stopped(args, stop_event)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        code = None
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    if code is None:  # quit at once: the signal that did it
        return exit_code_of_signal(stop_signals[-1]) if stop_signals else EXIT_SIGINT
    return exit_code_of_signal(stop_signals[0]) if stop_signals else code


def _run_until_stopped(args: argparse.Namespace, stop_event) -> int:
    import py_trees

    from executive.cell.open import UnsupportedCellError
    from executive.cell.report import trials_report, write_json_atomically
    from executive.cell.run import RunOptions, run_tree_trials
    from executive.tree.compiler import compile_tree
    from executive.tree.video import VideoError

    try:
        cell = load_cell(args.cell)
    except ConfigError as error:
        print_problems(error)
        return EXIT_BAD_INPUT
    seed = cell.config.seed if args.seed is None else args.seed
    trials = args.trials or 1
    if seed + trials - 1 >= SEED_LIMIT:
        given = "--seed" if args.seed is not None else f"{cell.path}: seed"
        print(
            f"error: {given} {seed} with --trials {trials} runs seeds up to {seed + trials - 1}, "
            f"outside 0..{SEED_LIMIT - 1}",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    seeds = [seed + offset for offset in range(trials)]
    mode = "heuristic" if args.heuristic else "planned"
    print(f"compiled tree ({mode}):")
    print(py_trees.display.ascii_tree(compile_tree(cell.config, mode=mode)))

    def show(report: dict[str, Any]) -> None:
        verdict = "SUCCESS" if report["success"] else "FAILED"
        if report["interrupted"] is not None:
            verdict = "INTERRUPTED"
        elif report.get("error"):  # a seed whose scene could not be built (--trials)
            verdict = f"FAILED ({report['error']})"
        print(f"{report['cell']} seed {report['seed']}: {verdict} ({report['duration_s']:.2f} s)")
        print(_step_table(report))
        print(_object_table(report))
        if report["operator_request"]:
            print(f"  operator request: {report['operator_request']}")
        for note in report["notes"]:
            print(f"  note: {note}")

    from executive.backends.session import SceneError, SimulationError

    options = RunOptions(
        heuristic=args.heuristic,
        log_path=args.log,
        video_path=args.video,
        stop_event=stop_event,
        on_line=lambda line: print(line, flush=True),
        on_report=show,
        # --trials: a seed whose scene cannot be built is one failed trial (exit 1), not a lost
        # run; a single run still refuses it (exit 2).
        report_scene_failures=bool(args.trials),
    )
    try:
        reports = run_tree_trials(cell, seeds, options)
    except UnsupportedCellError as error:
        print(f"error: {cell.path}: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except SceneError as error:
        print(f"error: {cell.path}: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except VideoError as error:
        print(f"error: --video: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except SimulationError as error:
        print(f"error: {cell.path}: simulation: {error}", file=sys.stderr)
        return EXIT_TASK_FAILED
    finally:
        from executive.tree.skill_leaves import wait_for_abandoned_plans

        if wait_for_abandoned_plans():  # else the process can abort at exit (exit 134)
            logger.info("waited for an abandoned plan to stop")
    if not reports:
        print("interrupted before the first run", file=sys.stderr)
        return EXIT_TASK_FAILED
    payload = trials_report(reports, seeds) if args.trials else reports[0]
    if args.trials:
        finished = payload["finished"]
        if payload["interrupted"] is not None:
            where = payload["interrupted"]
            print(
                f"interrupted: seed {where['seed']}"
                + (f" in {where['node']}" if where["node"] else " (before it started)")
                + f"; {finished} of {len(seeds)} trials finished"
            )
        if finished:
            print(
                f"success rate: {payload['success_rate']:.2f} over {finished} seeds "
                f"({seeds[0]}..{seeds[finished - 1]})"
            )
    if args.report:
        write_json_atomically(args.report, payload)
        print(f"report written to {args.report}")
    if args.log:
        print(f"run log written to {args.log} (executive replay {args.log})")
    if args.video:
        print(f"video written to {args.video}")
    return EXIT_SUCCESS if all(report["success"] for report in reports) else EXIT_TASK_FAILED
