"""``executive run``: run a cell's behavior tree in simulation and report the outcome."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from executive.commands.common import (
    EXIT_BAD_INPUT,
    EXIT_SUCCESS,
    EXIT_TASK_FAILED,
    non_negative_int,
    positive_int,
    print_problems,
)
from executive.config.loading import ConfigError, load_cell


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
    import signal
    import threading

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
    seeds = [seed + offset for offset in range(args.trials or 1)]
    mode = "heuristic" if args.heuristic else "planned"
    print(f"compiled tree ({mode}):")
    print(py_trees.display.ascii_tree(compile_tree(cell.config, mode=mode)))

    def show(report: dict[str, Any]) -> None:
        verdict = "SUCCESS" if report["success"] else "FAILED"
        print(f"{report['cell']} seed {report['seed']}: {verdict} ({report['duration_s']:.2f} s)")
        print(_step_table(report))
        print(_object_table(report))
        if report["operator_request"]:
            print(f"  operator request: {report['operator_request']}")
        for note in report["notes"]:
            print(f"  note: {note}")

    from executive.backends.session import SceneError, SimulationError

    stop_event = threading.Event()

    def request_stop(signum, frame) -> None:
        if stop_event.is_set():
            raise KeyboardInterrupt  # a second Ctrl-C: stop at once
        print("interrupt: halting the tree after this tick (Ctrl-C again to quit at once)", file=sys.stderr)
        stop_event.set()

    options = RunOptions(
        heuristic=args.heuristic,
        log_path=args.log,
        video_path=args.video,
        stop_event=stop_event,
        on_line=lambda line: print(line, flush=True),
        on_report=show,
    )
    previous_handler = signal.signal(signal.SIGINT, request_stop)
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
        signal.signal(signal.SIGINT, previous_handler)
        from executive.tree.skill_leaves import wait_for_abandoned_plans

        if wait_for_abandoned_plans():  # else the process can abort at exit (exit 134)
            print("waited for an abandoned plan to reach its time limit", file=sys.stderr)
    if not reports:
        print("interrupted before the first run", file=sys.stderr)
        return EXIT_TASK_FAILED
    payload = trials_report(reports) if args.trials else reports[0]
    if args.trials:
        print(
            f"success rate: {payload['success_rate']:.2f} over {len(reports)} seeds ({seeds[0]}..{seeds[len(reports) - 1]})"
        )
    if args.report:
        write_json_atomically(args.report, payload)
        print(f"report written to {args.report}")
    if args.log:
        print(f"run log written to {args.log} (executive replay {args.log})")
    if args.video:
        print(f"video written to {args.video}")
    return EXIT_SUCCESS if all(report["success"] for report in reports) else EXIT_TASK_FAILED
