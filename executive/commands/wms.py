"""``executive wms submit / watch``: a small WMS client for people and scripts (docs/wms.md).

- ``submit ORDER.json [--wait]``: sends the order as it is written (the service validates
  it) and prints the ack; with ``--wait``, follows it to its end. Exit 0: ACCEPTED or
  DUPLICATE (with ``--wait``: it ended FINISHED); 1: it ended FAILED or CANCELED, or the
  service went away; 2: REJECTED, bad input, or no service answers.
- ``credentials FOLDER``: writes zenoh's user-password dictionary for the secured service and
  one client configuration per user (:mod:`executive.wms.credentials`).
- ``watch [ORDER_ID]``: prints the cell's state (or the order's) as it changes, from its
  current state on; with ORDER_ID it exits when the order ends (0 FINISHED, 1 FAILED or
  CANCELED), else at Ctrl-C.

With no flags the client connects to the documented loopback endpoint (tcp/127.0.0.1:7450)
and finds the cell from the order's ``destination.bin_id`` (submit) or from the services'
liveliness tokens (watch).
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
from pathlib import Path

from executive.commands.common import (
    EXIT_BAD_INPUT,
    EXIT_SUCCESS,
    EXIT_TASK_FAILED,
    Output,
    claim_outputs,
    positive_seconds,
)
from executive.config.messages import one_line

MAX_ORDER_FILE_BYTES = 16 * 1024 * 1024  # the service caps payloads itself; this bounds the read


def _common(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--connect",
        metavar="ENDPOINT",
        action="append",
        help="the service's zenoh endpoint (default: the --zenoh-config file's, else tcp/127.0.0.1:7450)",
    )
    parser.add_argument(
        "--zenoh-config", type=Path, metavar="FILE", help="zenoh JSON5 configuration (credentials, endpoints)"
    )
    parser.add_argument("--key-prefix", default="stow", help="the service's wms.key_prefix (default stow)")


def register(subparsers: argparse._SubParsersAction) -> None:
    wms = subparsers.add_parser(
        "wms", help="a WMS client: submit stow orders, watch their state (docs/wms.md)"
    )
    commands = wms.add_subparsers(dest="wms_command", required=True, metavar="COMMAND")
    submit = commands.add_parser("submit", help="send a stow order (JSON) to the cell's service")
    submit.add_argument("order", type=Path, metavar="ORDER.json")
    submit.add_argument(
        "--wait", action="store_true", help="follow the order to its end (exit 0 FINISHED, 1 not)"
    )
    submit.add_argument(
        "--report", type=Path, metavar="PATH", help="with --wait: write the run report as JSON"
    )
    submit.add_argument(
        "--timeout", type=positive_seconds, metavar="SECONDS", help="with --wait: give up after this long"
    )
    _common(submit)
    submit.set_defaults(handler=run_submit)
    watch = commands.add_parser("watch", help="print the cell's (or one order's) state as it changes")
    watch.add_argument("order_id", nargs="?", metavar="ORDER_ID")
    watch.add_argument("--cell", metavar="CELL_ID", help="the cell (default: the one service reachable)")
    _common(watch)
    watch.set_defaults(handler=run_watch)
    credentials = commands.add_parser(
        "credentials",
        help="make the users and passwords of the secured service (cell_configs/zenoh/wms_secure.json5)",
    )
    credentials.add_argument(
        "folder",
        type=Path,
        metavar="FOLDER",
        help="where to write usrpwd.txt and the client files (e.g. out/wms/credentials)",
    )
    credentials.add_argument(
        "--endpoint",
        default=None,
        help="the endpoint the client files connect to (default tcp/127.0.0.1:7450)",
    )
    credentials.set_defaults(handler=run_credentials)


def _open_client(args: argparse.Namespace, cell_id: str | None):
    """``(client, None)`` or ``(None, exit code)`` after printing why not."""
    from executive.wms.client import WmsClient, WmsUnavailable
    from executive.wms.layout import WmsKeys
    from executive.wms.sessions import DEFAULT_ENDPOINT, ZenohConfigError, client_config

    try:
        config = client_config(args.connect, args.zenoh_config)
    except ZenohConfigError as error:
        print(f"error: --zenoh-config: {error}", file=sys.stderr)
        return None, EXIT_BAD_INPUT
    where = ", ".join(args.connect or ([] if args.zenoh_config else [DEFAULT_ENDPOINT])) or str(
        args.zenoh_config
    )
    try:
        client = WmsClient(config, WmsKeys(args.key_prefix, cell_id or "_"), where=where)
    except WmsUnavailable as error:
        print(f"error: {one_line(str(error))}", file=sys.stderr)
        return None, EXIT_BAD_INPUT
    return client, None


def _print_state(state) -> None:
    line = f"{state.order_id} update {state.order_update_id}: {state.status}"
    if state.step:
        line += f" ({state.step})"
    for error in state.errors:
        line += f"; {error.error_type}: {error.description}"
    if state.status == "FINISHED" and state.report is not None:
        report = state.report
        steps = ", ".join(f"{step['skill']} {step['status']}" for step in report["steps"])
        line += f": success {report['success']}, {steps}, {report['duration_s']:.1f} s"
    print(one_line(line), flush=True)


def _exit_code_of(state) -> int:
    return EXIT_SUCCESS if state.status == "FINISHED" else EXIT_TASK_FAILED


def run_submit(args: argparse.Namespace) -> int:
    from executive.cell.report import write_json_atomically
    from executive.wms.client import ServiceGone, WmsUnavailable

    if args.report is not None and not args.wait:
        print("error: --report needs --wait (the report exists once the order ends)", file=sys.stderr)
        return EXIT_BAD_INPUT
    claim = claim_outputs(Output("--report", args.report))
    if claim is None:
        return EXIT_BAD_INPUT
    with claim:
        where = f"error: {one_line(str(args.order))}"
        try:
            with args.order.open("rb") as stream:
                payload = stream.read(MAX_ORDER_FILE_BYTES + 1)
        except OSError as error:
            print(f"{where}: cannot read ({error.strerror})", file=sys.stderr)
            return EXIT_BAD_INPUT
        try:
            data = json.loads(payload.decode("utf-8"))
        except (UnicodeDecodeError, ValueError, RecursionError) as error:
            print(f"{where}: not a JSON order ({one_line(str(error))[:200]})", file=sys.stderr)
            return EXIT_BAD_INPUT
        destination = data.get("destination") if isinstance(data, dict) else None
        cell_id = destination.get("bin_id") if isinstance(destination, dict) else None
        order_id = data.get("order_id") if isinstance(data, dict) else None
        if not isinstance(cell_id, str) or not isinstance(order_id, str):
            print(f"{where}: an order needs order_id and destination.bin_id (docs/wms.md)", file=sys.stderr)
            return EXIT_BAD_INPUT
        client, code = _open_client(args, cell_id)
        if client is None:
            return code
        with client:
            acks: list = []

            def send() -> None:
                acks.append(client.submit(payload))
                ack = acks[0]
                print(
                    one_line(
                        f"order {ack.order_id} update {ack.order_update_id}: {ack.result}"
                        + (f" ({ack.status})" if ack.status else "")
                    ),
                    flush=True,
                )
                for error in ack.errors:
                    print(
                        one_line(
                            f"{where}: {error.field + ': ' if error.field else ''}{error.error_type}: {error.description}"
                        ),
                        file=sys.stderr,
                    )
                if ack.result == "REJECTED":
                    raise _Rejected

            try:
                if not args.wait:
                    send()
                    return EXIT_SUCCESS
                final = client.follow(order_id, _print_state, started=send, timeout_s=args.timeout)
            except _Rejected:
                return EXIT_BAD_INPUT
            except WmsUnavailable as error:
                print(f"error: {one_line(str(error))}", file=sys.stderr)
                return EXIT_BAD_INPUT
            except (ServiceGone, TimeoutError) as error:
                print(f"error: {one_line(str(error))}", file=sys.stderr)
                return EXIT_TASK_FAILED
        if args.report is not None and final.report is not None:
            write_json_atomically(args.report, final.report)
            print(f"report written to {args.report}")
        return _exit_code_of(final)


class _Rejected(Exception):
    pass


def run_watch(args: argparse.Namespace) -> int:
    from executive.wms.client import ServiceGone, WmsUnavailable
    from executive.wms.messages import CellState

    cell_id = args.cell
    if cell_id is None:
        finder, code = _open_client(args, None)
        if finder is None:
            return code
        with finder:
            cells = finder.discover_cells(args.key_prefix)
        if len(cells) != 1:
            found = f"found {', '.join(cells)}" if cells else "found none"
            print(
                f"error: --cell: give the cell: {len(cells)} WMS services under {args.key_prefix}/*/wms/v1 "
                f"at {finder.where} ({found})",
                file=sys.stderr,
            )
            return EXIT_BAD_INPUT
        cell_id = cells[0]
    client, code = _open_client(args, cell_id)
    if client is None:
        return code
    with client:
        try:
            if args.order_id is not None:
                if client.order_state(args.order_id) is None:
                    print(f"error: {cell_id} holds no order {one_line(args.order_id)!r}", file=sys.stderr)
                    return EXIT_BAD_INPUT
                return _exit_code_of(client.follow(args.order_id, _print_state))
            _watch_cell(client, CellState)
        except WmsUnavailable as error:
            print(f"error: {one_line(str(error))}", file=sys.stderr)
            return EXIT_BAD_INPUT
        except ServiceGone as error:
            print(f"error: {one_line(str(error))}", file=sys.stderr)
            return EXIT_TASK_FAILED
    return EXIT_SUCCESS


def _cell_line(state) -> str:
    running = (
        "-" if state.running is None else f"{state.running.order_id} ({state.running.step or 'starting'})"
    )
    return (
        f"{state.cell_id}: {'PAUSED' if state.paused else 'running'}, robot "
        f"{'online' if state.robot_online else 'OFFLINE'}; running {running}; {state.waiting_count} waiting; "
        f"{state.finished_count} finished, {state.failed_count} failed, {state.canceled_count} canceled"
    )


def _watch_cell(client, model) -> None:
    """Prints the cell's state line whenever it changes (heartbeats that change nothing are
    not printed), until Ctrl-C (the caller's)."""
    last = [None]
    lock = threading.Lock()

    def show(state) -> None:
        line = _cell_line(state)
        with lock:
            if line != last[0]:
                last[0] = line
                print(one_line(line), flush=True)

    def receive(sample) -> None:
        try:
            show(model.model_validate_json(sample.payload.to_bytes()))
        except ValueError:
            pass

    subscriber = client.subscribe(client.keys.state, receive)
    try:
        show(client.cell_state())
        threading.Event().wait()
    finally:
        subscriber.undeclare()


def run_credentials(args: argparse.Namespace) -> int:
    from executive.wms.credentials import write_credentials
    from executive.wms.sessions import DEFAULT_ENDPOINT

    if claim_outputs(Output("FOLDER", args.folder, directory=True)) is None:
        return EXIT_BAD_INPUT
    try:
        written = write_credentials(args.folder, args.endpoint or DEFAULT_ENDPOINT)
    except OSError as error:
        print(f"error: {one_line(str(args.folder))}: cannot write ({error.strerror})", file=sys.stderr)
        return EXIT_BAD_INPUT
    for what, path in written.items():
        print(f"wrote {path} ({what})")
    return EXIT_SUCCESS
