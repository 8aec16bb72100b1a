"""``executive demo record``: execute skills with explicit parameters and save the keyframes as a demonstration."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from executive.commands.common import (
    EXIT_BAD_INPUT,
    EXIT_SUCCESS,
    EXIT_TASK_FAILED,
    Output,
    claim_outputs,
    load_supported_cell,
    non_negative_int,
)


def register(subparsers: argparse._SubParsersAction) -> None:
    from skills.registry import skill_names

    demo = subparsers.add_parser("demo", help="record demonstrations")
    demo_commands = demo.add_subparsers(dest="demo_command", required=True)
    record = demo_commands.add_parser(
        "record", help="execute skills with explicit parameters and save the keyframes as a demonstration"
    )
    record.add_argument("cell", type=Path)
    record.add_argument("--seed", type=non_negative_int, help="scene seed (default: the cell's)")
    for name in skill_names():
        record.add_argument(f"--{name}", metavar="NAME=VALUE,...", help=f"{name} parameters (physical units)")
    record.add_argument("--out", type=Path, required=True, help="demonstration file (.yaml)")
    record.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """``executive demo record``: the output checked first (exit 2), then the recording."""
    claim = claim_outputs(Output("--out", args.out))
    if claim is None:
        return EXIT_BAD_INPUT
    with claim:
        return _record(args)


def _record(args: argparse.Namespace) -> int:
    from executive.config.demonstrations import write_demonstration
    from executive.demonstration_recording import RecordingError, record_demonstration
    from skills.parameter_spaces import ParameterError, ParameterSpace
    from skills.registry import skill_names

    cell = load_supported_cell(args.cell)
    if cell is None:
        return EXIT_BAD_INPUT
    steps = {step.skill: step for step in cell.config.skills}
    chosen = [name for name in skill_names() if getattr(args, name, None) is not None]
    if not chosen:
        flags = ", ".join(f"--{name}" for name in skill_names())
        print(f"error: give the parameters of at least one skill ({flags})", file=sys.stderr)
        return EXIT_BAD_INPUT
    parameters = {}
    for name in chosen:
        if name not in steps:
            print(f"error: {cell.path}: skill {name!r} is not a step of this cell", file=sys.stderr)
            return EXIT_BAD_INPUT
        try:
            parameters[name] = ParameterSpace.from_bounds(name, steps[name].bounds).parse(getattr(args, name))
        except ParameterError as error:
            print(f"error: --{name}: {error}", file=sys.stderr)
            return EXIT_BAD_INPUT
    seed = cell.config.seed if args.seed is None else args.seed
    try:
        demonstration = record_demonstration(cell, seed, parameters)
    except RecordingError as error:
        print(f"error: {error}", file=sys.stderr)
        return EXIT_TASK_FAILED
    command = "executive demo record " + " ".join(
        [str(args.cell), f"--seed {seed}"]
        + [f'--{name} "{getattr(args, name)}"' for name in chosen]
        + [f"--out {args.out}"]
    )
    try:
        relative = cell.path.resolve().relative_to(Path(__file__).resolve().parents[2] / "cell_configs")
    except ValueError:
        relative = cell.path
    write_demonstration(args.out, demonstration, cell=str(relative), command=command)
    print(f"demonstration of {', '.join(chosen)} on {cell.config.cell_id} seed {seed}: {args.out}")
    return EXIT_SUCCESS
