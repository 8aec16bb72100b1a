"""``executive serve``: run a cell as a long-lived stow-order service over zenoh (docs/wms.md).

The composition of :class:`executive.wms.service.WmsService` with the real skill chain
(:class:`executive.wms.execution.CellOrderRunner`): the cell's robot in process or over
zenoh, as its ``backend`` says; its ``wms`` section (endpoints, key prefix, zenoh
configuration, journal, heartbeat, payload cap, retries of interrupted orders).

Exit codes: 2 bad input (the cell, an option, a zenoh configuration that cannot be read, a
journal that cannot be opened, endpoints that cannot be listened on), 130 / 143 stopped by
SIGINT / SIGTERM (the normal way to stop it: the running order's tree halts, the arm stops,
the order is recorded interrupted).
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading
from pathlib import Path

from executive.commands.common import (
    EXIT_BAD_INPUT,
    EXIT_SUCCESS,
    Output,
    claim_outputs,
    exit_code_of_signal,
    exit_now_if_the_command,
    load_supported_cell,
    non_negative_int,
    stop_on_signals,
)


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "serve", help="serve the cell to a warehouse management system: stow orders over zenoh (docs/wms.md)"
    )
    parser.add_argument("cell", type=Path, metavar="CELL.yaml")
    parser.add_argument("--heuristic", action="store_true", help="run the skills with heuristic parameters")
    parser.add_argument(
        "--seed", type=non_negative_int, help="scene seed of every order (default: the cell's seed)"
    )
    parser.add_argument(
        "--zenoh-config",
        type=Path,
        metavar="FILE",
        help="zenoh JSON5 configuration (access control, authentication, endpoints); default: the "
        "cell's wms.zenoh_config, else no access control on wms.endpoints",
    )
    parser.add_argument(
        "--journal",
        type=Path,
        metavar="PATH",
        help="the order journal (default: wms.journal_path or out/wms/CELL_ID.sqlite3)",
    )
    parser.add_argument(
        "--paused",
        action="store_true",
        help="start with the queue paused (resume with the instant action resume)",
    )
    # The service logs each order at INFO: shown by default; -q (executive's) leaves
    # warnings and errors.
    parser.set_defaults(handler=run, default_log_level=logging.INFO)


def run(args: argparse.Namespace) -> int:
    """``executive serve``: checks everything before listening, then serves until stopped."""
    from executive.wms.service import default_journal_path
    from executive.wms.sessions import ZenohConfigError, service_config

    cell = load_supported_cell(args.cell)
    if cell is None:
        return EXIT_BAD_INPUT
    settings = cell.config.wms
    file = args.zenoh_config
    flag = "--zenoh-config"
    if file is None and settings.zenoh_config is not None:
        file, flag = cell.resolve(settings.zenoh_config), f"{cell.path}: wms.zenoh_config"
    try:
        config = service_config(settings, file)
    except ZenohConfigError as error:
        print(f"error: {flag}: {error}", file=sys.stderr)
        return EXIT_BAD_INPUT
    journal = args.journal or (
        Path(settings.journal_path) if settings.journal_path else default_journal_path(cell)
    )
    # NB: one service per journal: a second one would "recover" the first's running order.
    claim = claim_outputs(Output("--journal", journal))
    if claim is None:
        return EXIT_BAD_INPUT
    with claim:
        return _serve(args, cell, config, file, flag, journal)


def _serve(args: argparse.Namespace, cell, config, file: Path | None, flag: str, journal: Path) -> int:
    """Serves ``cell`` with its journal claimed, until SIGINT or SIGTERM."""
    import zenoh

    from executive.wms.execution import CellOrderRunner
    from executive.wms.journal import JournalError
    from executive.wms.service import WmsService

    seed = cell.config.seed if args.seed is None else args.seed
    service = WmsService(
        cell,
        CellOrderRunner(cell, heuristic=args.heuristic, seed=seed),
        zenoh_config=config,
        journal_path=journal,
        start_paused=args.paused,
    )
    stop = threading.Event()
    with stop_on_signals(stop) as received:
        try:
            service.start()
        except JournalError as error:
            print(f"error: --journal: {error}", file=sys.stderr)
            return EXIT_BAD_INPUT
        except zenoh.ZError as error:
            print(
                f"error: {flag if file else f'{cell.path}: wms.endpoints'}: cannot listen "
                f"({str(error).split(' at ')[0]})",
                file=sys.stderr,
            )
            return EXIT_BAD_INPUT
        try:
            recovered = service.recovered
            mode = "heuristic" if args.heuristic else "planned"
            print(
                f"serve: {cell.config.cell_id} takes stow orders under {service.keys.root} "
                f"({mode}, seed {seed}, journal {journal}; {len(recovered['waiting'])} waiting, "
                f"{len(recovered['failed'])} interrupted by a restart, {len(recovered['requeued'])} queued again"
                f"{'; queue paused' if args.paused else ''}); Ctrl-C to stop",
                flush=True,
            )
            while not stop.wait(0.5):
                pass
        finally:
            service.close()
        name = signal.Signals(received[-1]).name if received else "stop"
        print(f"serve: stopped ({name})", flush=True)
    code = exit_code_of_signal(received[-1]) if received else EXIT_SUCCESS
    exit_now_if_the_command(code)
    return code
