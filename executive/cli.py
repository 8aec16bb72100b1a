"""The ``executive`` command: one sub-command per verb, each in ``executive/commands/``.

Exit codes: 0 success, 1 the task failed or stopped, 2 bad input (a clear one-line message
per problem on stderr, never a traceback).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
from collections.abc import Sequence

from executive.commands import (
    bench,
    collect,
    demo,
    eval_dynamics,
    perceive,
    perception,
    replay,
    rl,
    robot_server,
    run,
    serve,
    skill,
    train,
    tree,
    validate,
    wms,
)
from executive.commands.common import EXIT_SIGINT, EXIT_SIGTERM, EXIT_SUCCESS
from executive.config.messages import one_line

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
    rl,
    perception,
    perceive,
    robot_server,
    serve,
    wms,
)


class ArgumentParser(argparse.ArgumentParser):
    """argparse's parser with its ``error:`` line kept to one line: a refused argument may
    hold a line break or a terminal control character, written escaped (every verb's
    parser is this class: subparsers take their parent's)."""

    def error(self, message: str):  # noqa: D102 - argparse's
        super().error(one_line(message))


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(
        prog="executive", description="Behavior-tree task executive for robotic shelf stowing."
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in COMMANDS:
        command.register(commands)
    return parser


class Terminated(BaseException):
    """SIGTERM (a supervisor's stop) raised in the main thread, as Ctrl-C raises
    KeyboardInterrupt, so every verb's cleanup runs (temporary files removed, locks released)."""


def _raise_terminated(signum, frame) -> None:
    raise Terminated


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``executive`` console command.

    A verb stopped by Ctrl-C or SIGTERM that does not handle them itself (``run`` and
    ``robot-server`` write their reports first) ends with one line, its outputs either
    complete or absent, and exit 130 or 143.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    in_main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _raise_terminated) if in_main_thread else None
    try:
        return int(args.handler(args))
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_SIGINT
    except Terminated:
        print("terminated", file=sys.stderr)
        return EXIT_SIGTERM
    except BrokenPipeError:
        # Output piped into e.g. `head`: stop quietly, as Unix tools do.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_SUCCESS
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
