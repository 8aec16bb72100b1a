"""The ``executive`` command: one sub-command per verb.

Exit codes: 0 success, 1 the task failed or stopped, 2 bad input (a clear one-line message
per problem on stderr, never a traceback).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from executive.config.loading import ConfigError, LoadedCell, load_cell

EXIT_SUCCESS, EXIT_TASK_FAILED, EXIT_BAD_INPUT = 0, 1, 2


def _non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if not 0 <= value < 2**32:
        raise argparse.ArgumentTypeError(f"must be within 0..{2**32 - 1}, got {value}")
    return value


def _positive_int(text: str) -> int:
    value = _non_negative_int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _describe_object(cell: LoadedCell, choice: Any) -> str:
    return choice.catalog if choice.catalog is not None else "random_box"


def summarise(cell: LoadedCell) -> str:
    """A short human summary of a valid cell."""
    config = cell.config
    backend = config.backend
    backend_text = (
        f"sim ({backend.control_rate_hz:g} Hz)"
        if backend.kind == "sim"
        else f"zenoh {backend.endpoints} {backend.key_prefix}"
    )
    shelf = config.shelf
    objects = ", ".join(_describe_object(cell, choice) for choice in config.shelf_objects.objects)
    tilt = config.shelf_objects.tilt_deg
    cameras = ", ".join(f"{c.name} {c.resolution_px[0]}x{c.resolution_px[1]}" for c in config.cameras)
    lines = [
        f"{config.cell_id}: valid ({cell.path})",
        f"  backend     {backend_text}",
        f"  shelf       {shelf.width_m:g} m wide, {shelf.depth_m:g} m deep, walls {shelf.wall_height_m:g} m",
        f"  on shelf    {len(config.shelf_objects.objects)} objects: {objects}; tilt {tilt.min:g}-{tilt.max:g} deg",
        f"  to stow     {_describe_object(cell, config.table_item.object)}",
        f"  skills      {' -> '.join(step.skill for step in config.skills)}",
        f"  cameras     {cameras}",
        f"  success     tilt <= {config.success.max_tilt_deg:g} deg, in shelf within {config.success.in_shelf_margin_m:g} m",
        f"  planner     {config.planner.optimizer}, {config.planner.samples} samples, model {config.model.kind}",
        f"  perception  {config.perception.source}; seed {config.seed}",
    ]
    return "\n".join(lines)


def _print_problems(error: ConfigError) -> None:
    for line in error.problems:
        print(f"error: {error.source}: {line}", file=sys.stderr)


def command_validate(args: argparse.Namespace) -> int:
    status = EXIT_SUCCESS
    for path in args.cells:
        try:
            cell = load_cell(path)
        except ConfigError as error:
            _print_problems(error)
            status = EXIT_BAD_INPUT
            continue
        print(summarise(cell))
    return status


def _object_table(report: dict[str, Any]) -> str:
    header = f"  {'object':<8} {'kind':<16} {'in shelf':>8} {'tilt deg':>9}  position m"
    rows = [header]
    for obj in report["objects"]:
        position = ", ".join(f"{v:+.3f}" for v in obj["position_m"])
        rows.append(
            f"  {obj['name']:<8} {obj['kind']:<16} {('yes' if obj['in_shelf'] else 'no'):>8} {obj['tilt_deg']:>9.1f}  ({position})"
        )
    return "\n".join(rows)


def command_run(args: argparse.Namespace) -> int:
    from executive.run_report import trials_report, write_json_atomically
    from executive.runner import UnsupportedCellError, run_trials

    try:
        cell = load_cell(args.cell)
    except ConfigError as error:
        _print_problems(error)
        return EXIT_BAD_INPUT
    seed = cell.config.seed if args.seed is None else args.seed
    seeds = [seed + offset for offset in range(args.trials or 1)]

    def show(report: dict[str, Any]) -> None:
        verdict = "SUCCESS" if report["success"] else "FAILED"
        print(f"{report['cell']} seed {report['seed']}: {verdict} ({report['duration_s']:.2f} s)")
        print(_object_table(report))
        for note in report["notes"]:
            print(f"  note: {note}")

    from executive.backends.sim.cell import SimulationError
    from executive.backends.sim.scene_sampling import SceneError

    try:
        reports = run_trials(cell, seeds, on_report=show)
    except UnsupportedCellError as error:
        print(f"error: {cell.path}: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except SceneError as error:
        print(f"error: {cell.path}: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except SimulationError as error:
        print(f"error: {cell.path}: simulation: {error}", file=sys.stderr)
        return EXIT_TASK_FAILED
    payload = trials_report(reports) if args.trials else reports[0]
    if args.trials:
        print(
            f"success rate: {payload['success_rate']:.2f} over {len(reports)} seeds ({seeds[0]}..{seeds[-1]})"
        )
    if args.report:
        write_json_atomically(args.report, payload)
        print(f"report written to {args.report}")
    return EXIT_SUCCESS if all(report["success"] for report in reports) else EXIT_TASK_FAILED


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="executive", description="Behavior-tree task executive for robotic shelf stowing."
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    validate = commands.add_parser("validate", help="check cell files and summarise them")
    validate.add_argument("cells", nargs="+", type=Path, metavar="CELL.yaml")
    validate.set_defaults(handler=command_validate)

    run = commands.add_parser("run", help="run a cell and report the outcome")
    run.add_argument("cell", type=Path, metavar="CELL.yaml")
    run.add_argument("--seed", type=_non_negative_int, help="scene seed (default: the cell's seed)")
    run.add_argument(
        "--trials", type=_positive_int, help="run seeds SEED..SEED+N-1 and report the success rate"
    )
    run.add_argument("--report", type=Path, help="write the run report as JSON")
    run.set_defaults(handler=command_run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``executive`` console command."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args))
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_TASK_FAILED
    except BrokenPipeError:
        # Output piped into e.g. `head`: stop quietly, as Unix tools do.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_SUCCESS


if __name__ == "__main__":
    sys.exit(main())
