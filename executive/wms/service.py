"""The stow-order service (``executive serve``): orders over zenoh, journaled, queued, run.

Keys: :mod:`executive.wms.layout`; messages: :mod:`executive.wms.messages`; docs/wms.md.

An order (a get or a put on ``P/order``) is decoded, checked against the journal (the same
order id and update id again: DUPLICATE; a smaller update id: REJECTED ``stale_update``),
validated against the cell and the robot (:func:`executive.wms.validation.order_problems`),
refused while the robot is offline, refused ``order_running`` / ``order_ended`` as an update
of an order that runs or ran; else it is written to the journal (durably) and only then
acknowledged ACCEPTED and queued. A bigger update id of a WAITING order replaces it (the old
row becomes REPLACED; the update keeps the order's place in its priority's FIFO).

One worker thread runs the queue: the next order (priority high first, FIFO within a
priority) goes RUNNING in the journal, then through the :class:`~executive.wms.execution.OrderRunner`,
then FINISHED / FAILED / CANCELED with its report and errors. Instant actions
(``P/instantActions``): ``cancel_order`` (a waiting order at once; the running one halts
its tree between ticks: the arm stopped and holding), ``pause`` / ``resume`` the queue (the
running order goes on), ``state_request``.

State: an :class:`~executive.wms.messages.OrderState` on ``P/state/<order_id>`` on each of its
changes, the :class:`~executive.wms.messages.CellState` on ``P/state`` on every change and every
``wms.heartbeat_period_s``; a get on ``P/state`` or ``P/state/<order_id>`` answers the current
one (any order the journal holds). Presence: the liveliness token ``P/alive``, declared last;
a zenoh cell's robot is online while its driver's token is (docs/zenoh-robot.md).

Every zenoh callback catches everything (zenoh would print and swallow it): a message that
cannot be read is answered REJECTED with its typed errors, logged in one line, and the
service goes on.

Lifecycle: ``WmsService(...)``; :meth:`start` (recover the journal, declare, start the
threads, declare the token last); :meth:`close` (token withdrawn, the running order
interrupted and recorded, zenoh closed).
"""

from __future__ import annotations

import functools
import json
import logging
import re
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zenoh

from executive.config.loading import LoadedCell
from executive.config.messages import one_line
from executive.config.schema import WmsConfig
from executive.wms.execution import OrderRunner, RunOutcome
from executive.wms.journal import Journal, JournalError, JournalRow, TransitionRefused
from executive.wms.layout import WmsKeys
from executive.wms.messages import (
    ENCODING,
    ID_PATTERN,
    PROTOCOL_VERSION,
    ActionResult,
    CellState,
    ErrorEntry,
    InstantAction,
    InstantActions,
    InstantActionsAck,
    MessageRejected,
    Order,
    OrderAck,
    OrderState,
    RunningOrder,
    WaitingOrder,
    decode,
    encode,
    now_timestamp,
    peek_ids,
)
from executive.wms.order_queue import OrderQueue
from executive.wms.sessions import driver_presence_key, driver_watch_config
from executive.wms.validation import order_problems

log = logging.getLogger(__name__)

STATE_WAITING_LIMIT = 100  # CellState.waiting lists at most this many (the rest: waiting_count)
WORKER_JOIN_S = 120.0  # a running order halts within a tick or two; a plan within a batch
_ID = re.compile(ID_PATTERN)


def default_journal_path(cell: LoadedCell) -> Path:
    """Where the journal lives when ``wms.journal_path`` is not given: ``out/wms/CELL_ID.sqlite3``."""
    return Path("out") / "wms" / f"{cell.config.cell_id}.sqlite3"


@dataclass
class _Running:
    row: JournalRow
    order: Order
    stop: threading.Event = field(default_factory=threading.Event)
    step: str | None = None
    cancel_requested: bool = False
    cancel_action: InstantAction | None = None


class WmsService:
    """The service of one cell (see the module docstring).

    Args:
        cell: The served cell.
        runner: What runs each order (the real chain: :class:`executive.wms.execution.CellOrderRunner`).
        zenoh_config: The service's zenoh configuration (:func:`executive.wms.sessions.service_config`).
        journal_path: The SQLite journal.
        start_paused: Start with the queue paused (recovered orders wait for ``resume``).
    """

    def __init__(
        self,
        cell: LoadedCell,
        runner: OrderRunner,
        *,
        zenoh_config: zenoh.Config,
        journal_path: Path,
        start_paused: bool = False,
    ):
        self.cell = cell
        self.settings: WmsConfig = cell.config.wms
        self.keys = WmsKeys(self.settings.key_prefix, cell.config.cell_id)
        self.runner = runner
        self.journal_path = Path(journal_path)
        self._zenoh_config = zenoh_config
        self._lock = threading.RLock()
        self._wake = threading.Condition(self._lock)
        self._queue = OrderQueue()
        self._running: _Running | None = None
        self._paused = start_paused
        self._presence_key = driver_presence_key(cell)
        self._robot_online = self._presence_key is None
        self._closing = False
        self._header_ids: dict[str, int] = {}
        self._sequence = 0
        self._next_sequence = 0
        self._counts = {"FINISHED": 0, "FAILED": 0, "CANCELED": 0}
        self._journal: Journal | None = None
        self._session: zenoh.Session | None = None
        self._entities: list = []
        self._token = None
        self._threads: list[threading.Thread] = []
        self._heartbeat_stop = threading.Event()
        self.recovered: dict[str, list[str]] = {"failed": [], "requeued": [], "waiting": []}
        self.rejected = 0  # messages answered REJECTED or refused (for logs and tests)

    # -- lifecycle -------------------------------------------------------------------------

    def start(self) -> None:
        """Opens and recovers the journal, opens zenoh, declares everything, the token last.

        Raises:
            executive.wms.journal.JournalError: The journal cannot be opened.
            zenoh.ZError: The endpoints cannot be listened on.
        """
        self._journal = Journal(self.journal_path)
        self._recover()
        try:
            self._session = zenoh.open(self._zenoh_config)
            session, keys = self._session, self.keys
            remote = zenoh.Locality.REMOTE
            self._entities += [
                session.declare_queryable(keys.order, self._on_order_query),
                session.declare_subscriber(keys.order, self._on_order_put, allowed_origin=remote),
                session.declare_queryable(keys.instant_actions, self._on_actions_query),
                session.declare_subscriber(keys.instant_actions, self._on_actions_put, allowed_origin=remote),
                session.declare_queryable(keys.state_queries, self._on_state_query),
            ]
            self._state_publisher = session.declare_publisher(keys.state, encoding=ENCODING)
            self._ack_publisher = session.declare_publisher(keys.ack, encoding=ENCODING)
            self._entities += [self._state_publisher, self._ack_publisher]
            with self._lock:
                self._publish_cell()
                for row in self._journal.waiting():
                    self._publish_order(row)
            threads = [(self._work, "wms-worker"), (self._beat, "wms-heartbeat")]
            if self._presence_key is not None:
                threads.append((self._watch_driver, "wms-driver-presence"))
            for target, name in threads:
                thread = threading.Thread(target=target, name=name, daemon=True)
                thread.start()
                self._threads.append(thread)
            self._token = session.liveliness().declare_token(keys.alive)  # LAST
        except BaseException:
            self._close_zenoh()
            self._journal.close()
            raise

    def close(self) -> None:
        """Withdraws the token, interrupts the running order (recorded as the restart rule
        says: FAILED ``interrupted_by_shutdown``, or queued again), closes zenoh and the
        journal (idempotent)."""
        if self._journal is None:
            return
        if self._token is not None:
            self._token.undeclare()
            self._token = None
        with self._lock:
            self._closing = True
            if self._running is not None:
                self._running.stop.set()
            self._wake.notify_all()
        self._heartbeat_stop.set()
        for thread in self._threads:
            thread.join(timeout=WORKER_JOIN_S)
        self._threads.clear()
        self._close_zenoh()
        self.runner.close()
        self._journal.close()
        self._journal = None

    def _close_zenoh(self) -> None:
        for entity in reversed(self._entities):
            try:
                entity.undeclare()
            except zenoh.ZError:
                pass
        self._entities.clear()
        if self._session is not None:
            self._session.close()
        self._session = None

    def __enter__(self) -> WmsService:
        self.start()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def _recover(self) -> None:
        journal = self._journal
        recovery = journal.recover(
            retries=self.settings.interrupted_retries,
            error=ErrorEntry(
                error_type="interrupted_by_restart",
                description="the service stopped or was killed while this order ran; the arm was not "
                "tracked from then on",
                hint="check the bin and the table before ordering it again",
            ).model_dump(),
            ended_at=now_timestamp(),
        )
        self.recovered["failed"] = [row.order_id for row in recovery.failed]
        self.recovered["requeued"] = [row.order_id for row in recovery.requeued]
        for row in journal.waiting():
            self._queue.push(row.order_id, row.order_update_id, row.priority, row.sequence)
        self.recovered["waiting"] = [entry.order_id for entry in self._queue.in_run_order()]
        counts = journal.counts()
        self._counts = {status: counts.get(status, 0) for status in self._counts}
        self._next_sequence = journal.next_sequence()
        for row in recovery.failed:
            log.warning(
                "recovered %s update %d: FAILED interrupted_by_restart", row.order_id, row.order_update_id
            )
        for row in recovery.requeued:
            log.warning(
                "recovered %s update %d: interrupted by a restart, queued again (%d of %d)",
                row.order_id,
                row.order_update_id,
                row.requeued,
                self.settings.interrupted_retries,
            )

    # -- messages --------------------------------------------------------------------------

    def _header(self, kind: str) -> dict[str, Any]:
        number = self._header_ids.get(kind, 0)
        self._header_ids[kind] = number + 1
        return {"header_id": number, "timestamp": now_timestamp(), "version": PROTOCOL_VERSION}

    def cell_state(self) -> CellState:
        """The current :class:`CellState` (a new header and sequence number)."""
        with self._lock:
            self._sequence += 1
            running = self._running
            return CellState(
                **self._header("cell_state"),
                cell_id=self.cell.config.cell_id,
                sequence=self._sequence,
                paused=self._paused,
                robot_online=self._robot_online,
                running=None
                if running is None
                else RunningOrder(
                    order_id=running.row.order_id,
                    order_update_id=running.row.order_update_id,
                    step=running.step,
                ),
                waiting=[
                    WaitingOrder(order_id=e.order_id, order_update_id=e.order_update_id, priority=e.priority)
                    for e in self._queue.in_run_order(STATE_WAITING_LIMIT)
                ],
                waiting_count=len(self._queue),
                finished_count=self._counts["FINISHED"],
                failed_count=self._counts["FAILED"],
                canceled_count=self._counts["CANCELED"],
            )

    def order_state(self, row: JournalRow) -> OrderState:
        """The :class:`OrderState` of a journal row (the running order's step from memory)."""
        with self._lock:
            running = self._running
            step = (
                running.step
                if running is not None
                and (running.row.order_id, running.row.order_update_id) == (row.order_id, row.order_update_id)
                else None
            )
            sku = json.loads(row.body)["item"]["sku"]
            return OrderState(
                **self._header("order_state"),
                cell_id=self.cell.config.cell_id,
                order_id=row.order_id,
                order_update_id=row.order_update_id,
                priority=row.priority,
                sku=sku,
                status=row.status,
                step=step if row.status == "RUNNING" else None,
                attempts=row.attempts,
                requeued=row.requeued,
                errors=[ErrorEntry(**error) for error in row.errors],
                report=row.report,
                accepted_at=row.accepted_at,
                started_at=row.started_at,
                ended_at=row.ended_at,
            )

    def _publish_cell(self) -> None:
        publisher = getattr(self, "_state_publisher", None)
        if publisher is not None and self._session is not None:
            try:
                publisher.put(encode(self.cell_state()))
            except zenoh.ZError as error:  # closing
                log.debug("state not published: %s", error)

    def _publish_order(self, row: JournalRow) -> None:
        if self._session is None:
            return
        try:
            self._session.put(
                self.keys.order_state(row.order_id), encode(self.order_state(row)), encoding=ENCODING
            )
        except zenoh.ZError as error:
            log.debug("order state not published: %s", error)

    def _changed(self, row: JournalRow | None) -> None:
        """Publishes the order's new state (its row read again) and the cell's."""
        if row is not None:
            fresh = self._journal.get(row.order_id, row.order_update_id)
            if fresh is not None:
                self._publish_order(fresh)
        self._publish_cell()

    # -- orders ----------------------------------------------------------------------------

    def _ack(self, order_id, update_id, result: str, *, status=None, errors=()) -> OrderAck:
        return OrderAck(
            **self._header("order_ack"),
            cell_id=self.cell.config.cell_id,
            order_id=order_id,
            order_update_id=update_id,
            result=result,
            status=status,
            errors=list(errors),
        )

    def handle_order(self, payload: bytes) -> OrderAck:
        """Decides on one order (see the module docstring); never raises."""
        max_bytes = self.settings.max_payload_bytes
        try:
            order = decode(Order, payload, max_bytes=max_bytes)
        except MessageRejected as rejected:
            order_id, update_id = peek_ids(payload, max_bytes)
            with self._lock:
                self.rejected += 1
                ack = self._ack(order_id, update_id, "REJECTED", errors=rejected.errors)
            log.warning("order REJECTED (%d bytes): %s", len(payload), one_line(str(rejected))[:300])
            return ack
        with self._lock:
            ack = self._decide(order)
        if ack.result == "REJECTED":
            log.warning(
                "order %s update %d REJECTED: %s",
                order.order_id,
                order.order_update_id,
                "; ".join(f"{e.error_type}: {e.description}" for e in ack.errors)[:300],
            )
        else:
            log.info("order %s update %d %s", order.order_id, order.order_update_id, ack.result)
        return ack

    def _decide(self, order: Order) -> OrderAck:
        journal = self._journal
        order_id, update_id = order.order_id, order.order_update_id

        def rejected(*errors: ErrorEntry) -> OrderAck:
            self.rejected += 1
            return self._ack(order_id, update_id, "REJECTED", errors=errors)

        same = journal.get(order_id, update_id)
        if same is not None:
            current = journal.current(order_id)
            return self._ack(order_id, update_id, "DUPLICATE", status=(current or same).status)
        latest = journal.latest_update_id(order_id)
        if latest is not None and update_id < latest:
            return rejected(
                ErrorEntry(
                    error_type="stale_update",
                    field="order_update_id",
                    description=f"{update_id} is below update {latest} of {order_id}, which this cell holds",
                )
            )
        problems = order_problems(order, self.cell)
        if problems:
            return rejected(*problems)
        if not self._robot_online:
            return rejected(
                ErrorEntry(
                    error_type="robot_offline",
                    description=f"the robot's driver is offline (no liveliness token on {self._presence_key})",
                    hint="start the robot's driver; orders are taken again once it is online",
                )
            )
        current = journal.current(order_id)
        replaces = None
        sequence = self._next_sequence
        if current is not None:
            if current.status == "RUNNING":
                return rejected(
                    ErrorEntry(
                        error_type="order_running",
                        field="order_update_id",
                        description=f"{order_id} update {current.order_update_id} is running; it cannot be updated",
                        hint="cancel it with the instant action cancel_order, then send a new order id",
                    )
                )
            if current.status != "WAITING":
                return rejected(
                    ErrorEntry(
                        error_type="order_ended",
                        field="order_id",
                        description=f"{order_id} ended {current.status}; send a new order id",
                    )
                )
            replaces, sequence = current.order_update_id, current.sequence
        try:
            journal.accept(
                order_id=order_id,
                order_update_id=update_id,
                priority=order.priority,
                sequence=sequence,
                body=order.model_dump_json(),
                accepted_at=now_timestamp(),
                replaces=replaces,
            )
        except (JournalError, TransitionRefused) as error:
            log.error("order %s update %d not journaled: %s", order_id, update_id, error)
            return rejected(ErrorEntry(error_type="internal", description=f"not journaled: {error}"))
        if replaces is None:
            self._next_sequence += 1
        self._queue.push(order_id, update_id, order.priority, sequence)
        row = journal.get(order_id, update_id)
        self._changed(row)
        self._wake.notify_all()
        return self._ack(order_id, update_id, "ACCEPTED", status="WAITING")

    # -- instant actions -------------------------------------------------------------------

    def handle_instant_actions(self, payload: bytes) -> InstantActionsAck:
        """Runs instant actions in order (see the module docstring); never raises."""
        try:
            message = decode(InstantActions, payload, max_bytes=self.settings.max_payload_bytes)
        except MessageRejected as rejected:
            with self._lock:
                self.rejected += 1
                ack = InstantActionsAck(
                    **self._header("actions_ack"), cell_id=self.cell.config.cell_id, errors=rejected.errors
                )
            log.warning(
                "instant actions REJECTED (%d bytes): %s", len(payload), one_line(str(rejected))[:300]
            )
            return ack
        with self._lock:
            results = [self._act(action) for action in message.actions]
            return InstantActionsAck(
                **self._header("actions_ack"), cell_id=self.cell.config.cell_id, results=results
            )

    def _act(self, action: InstantAction) -> ActionResult:
        def result(ok: bool, *errors: ErrorEntry) -> ActionResult:
            log.info(
                "instant action %s %s: %s", action.action_id, action.action_type, "FINISHED" if ok else errors
            )
            return ActionResult(
                action_id=action.action_id,
                action_type=action.action_type,
                result="FINISHED" if ok else "FAILED",
                errors=list(errors),
            )

        kind = action.action_type
        if kind == "pause":
            self._paused = True
            self._publish_cell()
            return result(True)
        if kind == "resume":
            self._paused = False
            self._wake.notify_all()
            self._publish_cell()
            return result(True)
        if kind == "state_request":
            self._publish_cell()
            if self._running is not None:
                self._publish_order(self._running.row)
            return result(True)
        # cancel_order
        if action.order_id is None:
            return result(
                False,
                ErrorEntry(
                    error_type="missing_field", field="order_id", description="cancel_order needs order_id"
                ),
            )
        current = self._journal.current(action.order_id)
        if current is None:
            return result(
                False,
                ErrorEntry(
                    error_type="unknown_order",
                    field="order_id",
                    description=f"this cell holds no order {action.order_id!r}",
                ),
            )
        if current.status == "WAITING":
            self._queue.remove(current.order_id)
            try:
                self._journal.end(
                    current.order_id,
                    current.order_update_id,
                    "CANCELED",
                    ended_at=now_timestamp(),
                    errors=[_canceled(action).model_dump()],
                    from_status="WAITING",
                )
            except (JournalError, TransitionRefused) as error:
                return result(False, ErrorEntry(error_type="internal", description=str(error)))
            self._counts["CANCELED"] += 1
            self._changed(current)
            return result(True)
        running = self._running
        if current.status == "RUNNING" and running is not None and running.row.order_id == current.order_id:
            running.cancel_requested = True
            running.cancel_action = action
            running.stop.set()  # the tree halts between ticks; the worker records CANCELED
            return result(True)
        return result(
            False,
            ErrorEntry(
                error_type="order_not_cancelable",
                field="order_id",
                description=f"{action.order_id} already ended {current.status}",
            ),
        )

    # -- the worker and the heartbeat ------------------------------------------------------

    def _work(self) -> None:
        while True:
            with self._wake:
                while not self._closing and (self._paused or not self._robot_online or not len(self._queue)):
                    self._wake.wait(0.5)
                if self._closing:
                    return
                entry = self._queue.pop()
                try:
                    self._journal.start(entry.order_id, entry.order_update_id, now_timestamp())
                except (JournalError, TransitionRefused) as error:
                    log.error("order %s not started: %s", entry.order_id, error)
                    continue
                row = self._journal.get(entry.order_id, entry.order_update_id)
                running = self._running = _Running(row=row, order=Order.model_validate_json(row.body))
                self._changed(row)
            log.info("order %s update %d RUNNING", row.order_id, row.order_update_id)
            try:
                outcome = self.runner.run(
                    running.order, running.stop, functools.partial(self._on_step, running)
                )
            except Exception as error:  # a failed run is an outcome; this is a bug
                log.exception("order %s: the runner failed", row.order_id)
                outcome = RunOutcome(
                    "FAILED",
                    errors=[ErrorEntry(error_type="internal", description=one_line(str(error))[:300])],
                )
            with self._lock:
                self._finish(running, outcome)
                self._running = None
                self._publish_cell()

    def _on_step(self, running: _Running, step: str) -> None:
        with self._lock:
            if running.step == step:
                return
            running.step = step
            self._publish_order(running.row)
            self._publish_cell()

    def _finish(self, running: _Running, outcome: RunOutcome) -> None:
        row = running.row
        status, errors = outcome.status, list(outcome.errors)
        requeue = False
        if outcome.interrupted:
            if running.cancel_requested:
                status, errors = "CANCELED", [_canceled(running.cancel_action)]
            elif self._closing:
                if row.requeued < self.settings.interrupted_retries:
                    requeue = True
                else:
                    status = "FAILED"
                    errors = [
                        ErrorEntry(
                            error_type="interrupted_by_shutdown",
                            description="the service was stopped while this order ran; the tree halted and "
                            "the arm stopped, holding what it held",
                            hint="check the bin and the table before ordering it again",
                        )
                    ]
            else:
                status, errors = (
                    "FAILED",
                    errors or [ErrorEntry(error_type="internal", description="interrupted")],
                )
        try:
            if requeue:
                self._journal.requeue(row.order_id, row.order_update_id)
                log.warning("order %s interrupted by the shutdown: queued again", row.order_id)
            else:
                self._journal.end(
                    row.order_id,
                    row.order_update_id,
                    status,
                    ended_at=now_timestamp(),
                    errors=[error.model_dump() for error in errors],
                    report=outcome.report,
                )
                self._counts[status] += 1
                log.info("order %s update %d %s", row.order_id, row.order_update_id, status)
        except (JournalError, TransitionRefused) as error:
            log.error("order %s: its end was not recorded: %s", row.order_id, error)
        self._changed(row)

    def _beat(self) -> None:
        while not self._heartbeat_stop.wait(self.settings.heartbeat_period_s):
            with self._lock:
                if self._closing:
                    return
                self._publish_cell()

    def _watch_driver(self) -> None:
        """A zenoh cell's driver presence: a client session to the driver's endpoints watching
        its liveliness token; opened again (every second) while no driver listens, and after
        the token vanished (the driver's process may come back)."""
        while not self._heartbeat_stop.is_set():
            try:
                session = zenoh.open(driver_watch_config(self.cell))
            except zenoh.ZError:
                self._heartbeat_stop.wait(1.0)
                continue
            gone = threading.Event()

            def on_presence(sample: zenoh.Sample, gone: threading.Event = gone) -> None:
                online = sample.kind == zenoh.SampleKind.PUT
                self._on_driver_presence(online, str(sample.key_expr))
                if not online:
                    gone.set()

            try:
                watch = session.liveliness().declare_subscriber(self._presence_key, on_presence, history=True)
                while not self._heartbeat_stop.is_set() and not gone.wait(0.5):
                    pass
                watch.undeclare()
            finally:
                session.close()

    def _on_driver_presence(self, online: bool, key: str) -> None:
        with self._lock:
            if online == self._robot_online:
                return
            self._robot_online = online
            log.warning("robot driver %s (%s)", "online" if online else "OFFLINE", key)
            self._wake.notify_all()
            self._publish_cell()

    # -- zenoh callbacks (never raise) -----------------------------------------------------

    def _on_order_query(self, query: zenoh.Query) -> None:
        with query:
            try:
                payload = b"" if query.payload is None else query.payload.to_bytes()
                query.reply(self.keys.order, encode(self.handle_order(payload)), encoding=ENCODING)
            except Exception:
                log.exception("order query not answered")

    def _on_order_put(self, sample: zenoh.Sample) -> None:
        try:
            self._ack_publisher.put(encode(self.handle_order(sample.payload.to_bytes())))
        except Exception:
            log.exception("order put not answered")

    def _on_actions_query(self, query: zenoh.Query) -> None:
        with query:
            try:
                payload = b"" if query.payload is None else query.payload.to_bytes()
                query.reply(
                    self.keys.instant_actions, encode(self.handle_instant_actions(payload)), encoding=ENCODING
                )
            except Exception:
                log.exception("instant actions query not answered")

    def _on_actions_put(self, sample: zenoh.Sample) -> None:
        try:
            self._ack_publisher.put(encode(self.handle_instant_actions(sample.payload.to_bytes())))
        except Exception:
            log.exception("instant actions put not answered")

    def _on_state_query(self, query: zenoh.Query) -> None:
        with query:
            try:
                self._answer_state(query)
            except Exception:
                log.exception("state query not answered")

    def _answer_state(self, query: zenoh.Query) -> None:
        key = str(query.key_expr)
        if key == self.keys.state:
            query.reply(self.keys.state, encode(self.cell_state()), encoding=ENCODING)
            return
        order_id = self.keys.order_id_of(key)
        if order_id is not None and _ID.match(order_id):
            row = self._journal.current(order_id)
            if row is None:
                error = ErrorEntry(
                    error_type="unknown_order",
                    field="order_id",
                    description=f"this cell holds no order {order_id!r}",
                )
                query.reply_err(encode(error), encoding=ENCODING)
            else:
                query.reply(key, encode(self.order_state(row)), encoding=ENCODING)
            return
        # A wildcard (e.g. P/state/**): the cell's state and every open order's.
        query.reply(self.keys.state, encode(self.cell_state()), encoding=ENCODING)
        with self._lock:
            rows = self._journal.waiting()
            if self._running is not None:
                rows.insert(
                    0, self._journal.get(self._running.row.order_id, self._running.row.order_update_id)
                )
        for row in rows:
            query.reply(self.keys.order_state(row.order_id), encode(self.order_state(row)), encoding=ENCODING)


def _canceled(action: InstantAction | None) -> ErrorEntry:
    return ErrorEntry(
        error_type="canceled",
        description="canceled by the instant action "
        + (f"{action.action_id}" if action is not None else "cancel_order"),
    )
