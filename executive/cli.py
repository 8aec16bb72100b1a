"""The ``executive`` command: one sub-command per verb, each in ``executive/commands/``.

Results (reports, tables, JSON) go to stdout; diagnostics go through :mod:`logging` to
stderr, configured here once (:func:`configure_logging`): ``-v`` shows progress notes
(INFO), ``-vv`` debugging detail, ``-q`` only errors. Both are accepted before the verb and
after it (``executive -v run CELL`` or ``executive run CELL -v``).

Exit codes: 0 success, 1 the task failed or stopped, 2 bad input (a clear one-line message
per problem on stderr, never a traceback).
"""

from __future__ import annotations

import argparse
import logging
import os
import signal
import sys
import threading
from collections.abc import Iterator, Sequence
from contextlib import contextmanager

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
    schema,
    serve,
    skill,
    train,
    tree,
    validate,
    wms,
)
from executive.commands.common import EXIT_BAD_INPUT, EXIT_SIGINT, EXIT_SIGTERM, EXIT_SUCCESS
from executive.config.messages import one_line

# The order of the verbs in ``executive --help``.
COMMANDS = (
    validate,
    run,
    tree,
    schema,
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

# The project's own packages: their loggers take the level -v / -q choose; other libraries'
# loggers stay at WARNING (or ERROR with -q), so -vv is this project's detail, not torch's.
PROJECT_LOGGERS = ("executive", "skills", "models", "perception")
LEVELS = (logging.ERROR, logging.WARNING, logging.INFO, logging.DEBUG)  # from quietest


def version() -> str:
    """The installed distribution's version, else the one ``pyproject.toml`` beside the
    package declares (a checkout run without installing), else ``unknown``."""
    from importlib import metadata

    try:
        return metadata.version("stowing-executive")
    except metadata.PackageNotFoundError:
        pass
    import tomllib
    from pathlib import Path

    try:
        with (Path(__file__).resolve().parents[1] / "pyproject.toml").open("rb") as stream:
            return str(tomllib.load(stream)["project"]["version"])
    except (OSError, KeyError, tomllib.TOMLDecodeError):
        return "unknown"


class HelpFormatter(argparse.HelpFormatter):
    """argparse's formatter with each option's default appended, ``(default: X)``, where the
    help does not already say it and there is one to show (not None, not a flag's False)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if (
            "%(default)" in text
            or "default" in text.lower()
            or default is None
            or default is False
            or default is argparse.SUPPRESS
            or default in ("", [])
            or not (action.option_strings or action.nargs in (argparse.OPTIONAL, argparse.ZERO_OR_MORE))
        ):
            return text
        return f"{text} (default: %(default)s)" if text else "default: %(default)s"


class ArgumentParser(argparse.ArgumentParser):
    """argparse's parser with its ``error:`` line kept to one line (a refused argument may
    hold a line break or a terminal control character, written escaped), the defaults shown
    in ``--help``, and ``-v`` / ``-q`` on every verb. Every verb's parser is this class:
    subparsers take their parent's."""

    def __init__(self, *args, top_level: bool = False, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)
        add_verbosity_options(self, top_level=top_level)

    def add_argument(self, *args, **kwargs):
        # NB: argparse shows no help line at all for an option without help; one with a
        # default then gets the default alone, so --help shows every default.
        default = kwargs.get("default")
        if "help" not in kwargs and default is not None and default is not False and args[0].startswith("-"):
            kwargs["help"] = "default: %(default)s"
        return super().add_argument(*args, **kwargs)

    def error(self, message: str):  # noqa: D102 - argparse's
        super().error(one_line(message))


def add_verbosity_options(parser: argparse.ArgumentParser, *, top_level: bool) -> None:
    """``-v`` / ``-q`` on ``parser``. Before the verb they count into ``verbose`` / ``quiet``;
    after it into ``verbose_after`` / ``quiet_after``, whose defaults are left out of the
    namespace (``SUPPRESS``): argparse copies a verb's namespace over its parent's, so a
    default there would erase what was given before the verb."""
    suffix = "" if top_level else "_after"
    default = 0 if top_level else argparse.SUPPRESS
    parser.add_argument(
        "-v",
        "--verbose",
        action="count",
        dest=f"verbose{suffix}",
        default=default,
        help="more diagnostics on stderr: -v progress notes, -vv debugging detail",
    )
    parser.add_argument(
        "-q",
        "--quiet",
        action="count",
        dest=f"quiet{suffix}",
        default=default,
        help="fewer diagnostics on stderr: only errors (serve and robot-server: warnings and errors)",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(
        prog="executive",
        description="Behavior-tree task executive for robotic shelf stowing.",
        top_level=True,
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {version()}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in COMMANDS:
        command.register(commands)
    return parser


def log_level(args: argparse.Namespace) -> int:
    """The level of the project's loggers: the verb's default (WARNING; the services, which
    log each order or connection, INFO), one step per ``-v`` up, per ``-q`` down."""
    steps = (
        getattr(args, "verbose", 0)
        + getattr(args, "verbose_after", 0)
        - getattr(args, "quiet", 0)
        - getattr(args, "quiet_after", 0)
    )
    start = LEVELS.index(getattr(args, "default_log_level", logging.WARNING))
    return LEVELS[min(max(start + steps, 0), len(LEVELS) - 1)]


@contextmanager
def configure_logging(level: int, prefix: str) -> Iterator[None]:
    """One stderr handler on the root logger, the project's loggers at ``level`` and the
    others at WARNING (ERROR when ``level`` is), while inside; what was there before is
    restored on exit (tests call :func:`main` many times in one process).

    Args:
        level: The project's loggers' level (:func:`log_level`).
        prefix: The start of each line, e.g. ``run`` (``run WARNING executive.x: ...``).
    """
    handler = logging.StreamHandler(sys.stderr)  # the stderr of now (a test's capture)
    handler.setFormatter(logging.Formatter(f"{prefix} %(levelname)s %(name)s: %(message)s"))
    root = logging.getLogger()
    loggers = [logging.getLogger(name) for name in PROJECT_LOGGERS]
    previous = (root.level, [logger.level for logger in loggers])
    root.addHandler(handler)
    root.setLevel(max(level, logging.WARNING))
    for logger in loggers:
        logger.setLevel(level)
    try:
        yield
    finally:
        root.removeHandler(handler)
        root.setLevel(previous[0])
        for logger, old_level in zip(loggers, previous[1]):
            logger.setLevel(old_level)


class Terminated(BaseException):
    """SIGTERM (a supervisor's stop) raised in the main thread, as Ctrl-C raises
    KeyboardInterrupt, so every verb's cleanup runs (temporary files removed, locks released)."""


def _raise_terminated(signum, frame) -> None:
    raise Terminated


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``executive`` console command.

    A verb stopped by Ctrl-C or SIGTERM that does not handle them itself (``run`` and
    ``robot-server`` write their reports first) ends with one line, its outputs either
    complete or absent, and exit 130 or 143. An installation without what ``make setup``
    installs (robosuite, one headless OpenCV) ends with one line saying so, exit 2.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    from executive.environment_check import installation_problem

    problem = installation_problem()
    if problem is not None:
        print(f"error: {problem}", file=sys.stderr)
        return EXIT_BAD_INPUT
    in_main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _raise_terminated) if in_main_thread else None
    try:
        with configure_logging(log_level(args), args.command):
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
