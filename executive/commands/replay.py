"""``executive replay``: print a run log (``executive run --log``) tick by tick."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from executive.commands.common import EXIT_BAD_INPUT, EXIT_SUCCESS


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("replay", help="print a run log (executive run --log) tick by tick")
    parser.add_argument("log", type=Path, metavar="LOG")
    parser.add_argument("--blackboard", action="store_true", help="also print each blackboard write")
    parser.add_argument("--tree", action="store_true", help="also print the compiled tree")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from executive.tree.run_log import LogError, format_record, read_log

    try:
        for record in read_log(args.log):
            if record["event"] == "start":
                print(
                    f"== {record['cell']} seed {record['seed']} ({record['mode']}), started {record['wall_clock']} =="
                )
                if args.tree:
                    print(record["tree"])
                continue
            for line in format_record(record, blackboard=args.blackboard):
                print(line)
    except LogError as error:
        print(f"error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return EXIT_SUCCESS
