"""``executive perceive``: estimate object poses from both cameras and compare them with ground truth."""

from __future__ import annotations

import argparse
from pathlib import Path

from executive.commands.common import EXIT_BAD_INPUT, Output, claim_outputs, non_negative_int, print_problems
from executive.config.loading import ConfigError, load_cell


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("perceive", help="estimate object poses from both cameras vs ground truth")
    parser.add_argument("cell", type=Path, metavar="CELL.yaml")
    parser.add_argument("--seed", type=non_negative_int, help="scene seed (default: the cell's seed)")
    parser.add_argument("--save-images", type=Path, metavar="DIR", help="write annotated camera images")
    parser.add_argument("--report", type=Path, metavar="PATH", help="write the per-object report as JSON")
    parser.add_argument("--json", type=Path, dest="report", help=argparse.SUPPRESS)  # the old name
    parser.add_argument(
        "--db",
        type=Path,
        default=Path("build/perception_db"),
        help="object database (missing entries are rendered)",
    )
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    claim = claim_outputs(
        Output("--report", args.report), Output("--save-images", args.save_images, directory=True)
    )
    if claim is None:
        return EXIT_BAD_INPUT
    with claim:
        from executive.perceive import command_perceive as perceive

        try:
            cell = load_cell(args.cell)
        except ConfigError as error:
            print_problems(error)
            return EXIT_BAD_INPUT
        return perceive(cell, args.seed, args.save_images, args.report, args.db)
