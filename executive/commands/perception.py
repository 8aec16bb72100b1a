"""``executive perception build-db``: render reference images of a cell's objects for the vision pipeline."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from executive.commands.common import EXIT_BAD_INPUT, Output, claim_outputs, print_problems
from executive.config.loading import ConfigError, load_cell


def register(subparsers: argparse._SubParsersAction) -> None:
    perception = subparsers.add_parser("perception", help="the vision pipeline's object database")
    perception_commands = perception.add_subparsers(
        dest="perception_command", required=True, metavar="COMMAND"
    )
    build_db = perception_commands.add_parser(
        "build-db", help="render reference images of the cell's objects"
    )
    build_db.add_argument("cell", type=Path, metavar="CELL.yaml")
    build_db.add_argument("--out", type=Path, default=Path("build/perception_db"), help="database folder")
    build_db.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    if claim_outputs(Output("--out", args.out, directory=True)) is None:
        return EXIT_BAD_INPUT
    from executive.perceive import command_build_database

    try:
        cell = load_cell(args.cell)
    except ConfigError as error:
        print_problems(error)
        return EXIT_BAD_INPUT
    return command_build_database(cell, args.out, " ".join(["executive", *sys.argv[1:]]))
