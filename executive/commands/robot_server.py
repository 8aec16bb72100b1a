"""``executive robot-server``: serve a zenoh cell's robot, simulated or real, in its own process.

The composition of the two drivers, each served by
:class:`executive.backends.zenoh.server.RobotServer` on the cell's ``backend.endpoints``
under its ``backend.key_prefix``; the executive then runs the zenoh cell file itself
(``executive run CELL.yaml``) in another process. docs/zenoh-robot.md has the protocol.

- ``--sim``: the cell's physical sections opened on the simulator (a copy of the cell with
  ``backend: {kind: sim, ...}`` from the zenoh block's ``simulator`` settings, through
  :func:`executive.cell.open.open_cell`), on the lockstep or the realtime clock.
- ``--kortex HOST``: a real Kinova Gen3 through Kinova's Kortex API
  (:class:`executive.backends.kortex.session.KortexSession`), on the realtime clock. Without
  Kinova's ``kortex_api`` wheel it stops with one line before opening zenoh.
  docs/kortex-gen3.md brings up a real cell.

Exit codes: 2 bad input (the cell, an option, no ``kortex_api`` wheel, an arm that cannot be
reached or is set up wrong), 130 / 143 stopped by SIGINT / SIGTERM (the normal way to stop it).
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading
from collections.abc import Callable
from pathlib import Path

from executive.commands.common import (
    EXIT_BAD_INPUT,
    EXIT_SUCCESS,
    EXIT_TASK_FAILED,
    exit_code_of_signal,
    non_negative_int,
    print_problems,
    stop_on_signals,
)
from executive.config.loading import ConfigError, LoadedCell, load_cell

CLOCKS = ("lockstep", "realtime")
KORTEX_PORT = 10000  # the Gen3's TCP API port


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "robot-server",
        help="serve a zenoh cell's robot, simulated (--sim) or a real Gen3 (--kortex HOST); "
        "the executive connects over zenoh",
    )
    parser.add_argument("cell", type=Path, metavar="CELL.yaml", help="a cell with backend.kind: zenoh")
    driver = parser.add_mutually_exclusive_group(required=True)
    driver.add_argument(
        "--sim", action="store_true", help="the simulated driver (robosuite, in this process)"
    )
    driver.add_argument(
        "--kortex",
        metavar="HOST",
        help="a real Kinova Gen3 at HOST (192.168.1.10 as shipped) through Kinova's kortex_api wheel "
        "(docs/kortex-gen3.md)",
    )
    parser.add_argument(
        "--kortex-port",
        type=_port,
        default=KORTEX_PORT,
        help=f"the arm's TCP API port (default {KORTEX_PORT})",
    )
    parser.add_argument(
        "--kortex-user",
        default="admin",
        help="Kortex login (default admin, as Kinova ships the arm: change it on the arm, pass yours)",
    )
    parser.add_argument(
        "--kortex-password",
        default="admin",
        help="Kortex password (default admin, as Kinova ships the arm: change it on the arm, pass yours)",
    )
    parser.add_argument(
        "--clock",
        choices=CLOCKS,
        help="--sim only. lockstep (default): the simulator advances only when the executive polls "
        "(reproducible); realtime: the arm moves one control step per control period of wall time, "
        "as a real one. A real arm (--kortex) always runs on the realtime clock",
    )
    parser.add_argument(
        "--seed", type=non_negative_int, help="--sim only: the first scene's seed (default: the cell's seed)"
    )
    # The driver logs each executive connecting and going at INFO: shown by default; -q
    # (executive's) leaves warnings and errors.
    parser.set_defaults(handler=run, default_log_level=logging.INFO)


def simulated_copy(cell: LoadedCell) -> LoadedCell:
    """The cell's physical sections on the simulator: ``backend: {kind: sim, <simulator>}``,
    ground-truth perception (the driver serves the true scene; the executive perceives), and
    ideal cameras (the simulator renders pinhole cameras; ``frame`` serves their images with
    that ideal calibration).

    Raises:
        ConfigError: The copy breaks the schema.
    """
    from pydantic import ValidationError

    from executive.config.loading import _format_validation_error, parse_data
    from executive.config.schema import CellConfig

    config = cell.config
    settings = config.backend.simulator
    data = config.model_dump(mode="json")
    data["backend"] = {"kind": "sim", **(settings.model_dump(mode="json") if settings is not None else {})}
    data["perception"] = {"source": "ground_truth"}
    for camera in data["cameras"]:
        camera["intrinsics"] = None
        camera["distortion"] = None
    try:
        simulated = parse_data(CellConfig, data)
    except ValidationError as error:
        raise ConfigError(cell.path, _format_validation_error(error)) from None
    return LoadedCell(config=simulated, catalog=cell.catalog, path=cell.path)


def _port(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a port number, got {text!r}") from None
    if not 1 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"must be within 1-65535, got {value}")
    return value


def run(args: argparse.Namespace) -> int:
    if args.kortex is not None:
        if args.clock == "lockstep":
            print("error: --clock lockstep needs --sim: a real arm moves on the wall clock", file=sys.stderr)
            return EXIT_BAD_INPUT
        if args.seed is not None:
            print("error: --seed needs --sim: a real arm cannot set up scenes", file=sys.stderr)
            return EXIT_BAD_INPUT
    try:
        cell = load_cell(args.cell)
    except ConfigError as error:
        print_problems(error)
        return EXIT_BAD_INPUT
    backend = cell.config.backend
    if backend.kind != "zenoh":
        print(
            f"error: {cell.path}: backend.kind is {backend.kind!r}; robot-server serves cells with "
            "backend.kind 'zenoh' (run a sim cell in process with `executive run`)",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    if args.kortex is not None:
        return _serve_kortex(cell, args)
    try:
        simulated = simulated_copy(cell)
    except ConfigError as error:
        print_problems(error)
        return EXIT_BAD_INPUT

    return _serve(cell, simulated, args.seed, args.clock or "lockstep")


def _serve_kortex(cell: LoadedCell, args: argparse.Namespace) -> int:
    """A real Gen3: the wheel checked first (before zenoh opens), then the arm, then served."""
    from executive.backends.kortex.api_connection import open_kortex_connection, require_kortex_api
    from executive.backends.kortex.connection import KortexError, KortexUnavailableError

    try:
        require_kortex_api()
    except KortexUnavailableError as error:
        print(f"error: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    from executive.backends.kortex.session import CONTROL_PERIOD_S, KortexSession
    from executive.backends.zenoh.server import RobotServer

    where = f"{args.kortex}:{args.kortex_port}"
    try:
        connection = open_kortex_connection(
            args.kortex, port=args.kortex_port, username=args.kortex_user, password=args.kortex_password
        )
    except KortexError as error:
        print(f"error: --kortex {args.kortex}: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        session = KortexSession(cell, connection)
    except KortexError as error:
        connection.close()
        print(f"error: --kortex {args.kortex}: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    backend = cell.config.backend
    server = RobotServer(
        session,
        key_prefix=backend.key_prefix,
        endpoints=backend.endpoints,
        multicast_scouting=backend.multicast_scouting,
        clock="realtime",
        driver=f"Kinova Gen3 + Robotiq 2F-85 at {where} (Kortex API)",
        control_period_s=CONTROL_PERIOD_S,
    )
    stop = threading.Event()

    def serve() -> None:
        while not stop.wait(0.5):
            pass

    return _serve_until_stopped(
        cell, server, "a real arm", f"realtime clock, Kinova Gen3 at {where}", serve, stop
    )


def _serve(cell: LoadedCell, simulated: LoadedCell, seed: int | None, clock: str) -> int:
    from executive.backends.session import SceneError, SimulationError
    from executive.backends.zenoh.server import OwnerThread, RobotServer
    from executive.cell.open import open_cell

    backend = cell.config.backend
    # The cameras render only where the executive will look through them (frame).
    render = cell.config.perception.source == "vision"
    try:
        session = open_cell(simulated, seed, render=render)
    except SceneError as error:
        print(f"error: {cell.path}: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except SimulationError as error:
        print(f"error: {cell.path}: simulation: {error}", file=sys.stderr)
        return EXIT_TASK_FAILED
    server = RobotServer(
        session,
        key_prefix=backend.key_prefix,
        endpoints=backend.endpoints,
        multicast_scouting=backend.multicast_scouting,
        clock=clock,
        driver="simulated Kinova Gen3 + Robotiq 2F-85 (robosuite)",
        control_period_s=1.0 / simulated.config.backend.control_rate_hz,
        reopen=lambda first_seed, scene_cell: open_cell(scene_cell, first_seed, render=render),
        owner=(owner := OwnerThread()),  # this thread made the rendering context
    )
    stop = threading.Event()
    return _serve_until_stopped(
        cell,
        server,
        f"seed {session.seed}",
        f"{clock} clock, simulated",
        lambda: owner.serve_until(stop),
        stop,
    )


def _serve_until_stopped(
    cell: LoadedCell, server, what: str, how: str, serve: Callable[[], object], stop: threading.Event
) -> int:
    """Starts ``server``, runs ``serve`` until SIGINT / SIGTERM set ``stop``, then closes the
    server and the session it serves (a rebuild may have replaced the first).

    Args:
        what: What is served, for the banner (``seed 0``, ``a real arm``).
        how: The banner's protocol remark (``lockstep clock, simulated``).
    """
    import zenoh

    backend = cell.config.backend
    with stop_on_signals(stop) as received:
        try:
            try:
                server.start()
            except zenoh.ZError as error:
                print(
                    f"error: {cell.path}: backend.endpoints: cannot listen on {', '.join(backend.endpoints)} "
                    f"({str(error).split(' at ')[0]})",
                    file=sys.stderr,
                )
                return EXIT_BAD_INPUT
            try:
                print(
                    f"robot-server: serving {cell.config.cell_id} {what} on {', '.join(backend.endpoints)} "
                    f"under {server.layout.root} (protocol v1, {how}); Ctrl-C to stop",
                    flush=True,
                )
                serve()
            finally:
                server.close()
            name = signal.Signals(received[-1]).name if received else "stop"
            print(f"robot-server: stopped ({name}) after {server.handled} commands", flush=True)
        finally:
            server.session.close()  # the session it serves now (a rebuild replaces the first)
    return exit_code_of_signal(received[-1]) if received else EXIT_SUCCESS
