"""The ``executive`` command: one sub-command per verb, each in ``executive/commands/``.

Exit codes: 0 success, 1 the task failed or stopped, 2 bad input (a clear one-line message
per problem on stderr, never a traceback).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

from executive.commands import (
    bench,
    collect,
    demo,
    eval_dynamics,
    perceive,
    perception,
    replay,
    robot_server,
    run,
    skill,
    train,
    tree,
    validate,
)
from executive.commands.common import EXIT_SUCCESS, EXIT_TASK_FAILED

# The order of the verbs in ``executive --help``.
COMMANDS = (
    validate,
    run,
    tree,
    replay,
    skill,
    collect,
    bench,
    demo,
    train,
    eval_dynamics,
    perception,
    perceive,
    robot_server,
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="executive", description="Behavior-tree task executive for robotic shelf stowing."
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in COMMANDS:
        command.register(commands)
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
