"""The order journal: every accepted order in SQLite (WAL mode), written before it is acknowledged.

One row per ``(order_id, order_update_id)`` (the primary key), holding the order as it was
accepted, its status (``WAITING``, ``RUNNING``, ``FINISHED``, ``FAILED``, ``CANCELED``, or
``REPLACED`` for an update a bigger one superseded while it waited), its errors and run
report, how many times it started and how many times a restart queued it again. Commits are
``synchronous=FULL``: once :meth:`Journal.accept` returns, the row survives a crash (kill -9,
power loss), so an ACCEPTED ack is never a lie.

Status transitions are guarded in SQL (``UPDATE ... WHERE status = ...``): an order starts
only from WAITING and ends only from RUNNING (or, canceled, from WAITING), so no order ends
FINISHED twice whatever the threads do. :meth:`Journal.recover`, at start-up, turns what was
RUNNING when the service died into FAILED ``interrupted_by_restart``, or into WAITING again
(``requeued`` + 1) while ``requeued`` is below the configured retries.

Lifecycle: ``Journal(path)`` opens (and creates) it; the service calls :meth:`recover` once,
then the other methods from any thread (one connection behind a lock); :meth:`close` at exit.
"""

from __future__ import annotations

import json
import sqlite3
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

SCHEMA_VERSION = 1

_SCHEMA = """
CREATE TABLE IF NOT EXISTS orders (
    order_id TEXT NOT NULL,
    order_update_id INTEGER NOT NULL,
    priority INTEGER NOT NULL,
    sequence INTEGER NOT NULL,
    body TEXT NOT NULL,
    status TEXT NOT NULL,
    attempts INTEGER NOT NULL DEFAULT 0,
    requeued INTEGER NOT NULL DEFAULT 0,
    errors TEXT NOT NULL DEFAULT '[]',
    report TEXT,
    accepted_at TEXT NOT NULL,
    started_at TEXT,
    ended_at TEXT,
    PRIMARY KEY (order_id, order_update_id)
);
CREATE INDEX IF NOT EXISTS orders_by_status ON orders (status);
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
"""

_COLUMNS = (
    "order_id, order_update_id, priority, sequence, body, status, attempts, requeued, errors, "
    "report, accepted_at, started_at, ended_at"
)


class JournalError(RuntimeError):
    """The journal cannot be opened or used (a file that is not a journal, a full disk)."""


class TransitionRefused(JournalError):
    """A status change from a status the order is not in (e.g. ending an order twice)."""


@dataclass(frozen=True)
class JournalRow:
    """One ``(order_id, order_update_id)`` as the journal holds it.

    Attributes:
        sequence: When the order (its first update) was accepted: FIFO within a priority.
        body: The order as accepted (its JSON, re-encoded by the model).
        errors: ErrorEntry dicts.
        report: The run report, once it ran.
    """

    order_id: str
    order_update_id: int
    priority: int
    sequence: int
    body: str
    status: str
    attempts: int
    requeued: int
    errors: list[dict[str, Any]]
    report: dict[str, Any] | None
    accepted_at: str
    started_at: str | None
    ended_at: str | None


def _row(values: tuple) -> JournalRow:
    (order_id, update_id, priority, sequence, body, status, attempts, requeued, errors, report, *times) = (
        values
    )
    return JournalRow(
        order_id=order_id,
        order_update_id=update_id,
        priority=priority,
        sequence=sequence,
        body=body,
        status=status,
        attempts=attempts,
        requeued=requeued,
        errors=json.loads(errors),
        report=None if report is None else json.loads(report),
        accepted_at=times[0],
        started_at=times[1],
        ended_at=times[2],
    )


@dataclass(frozen=True)
class Recovery:
    """What :meth:`Journal.recover` found: the orders a restart interrupted.

    Attributes:
        failed: Now FAILED ``interrupted_by_restart``.
        requeued: WAITING again (their ``requeued`` counts this time).
    """

    failed: list[JournalRow]
    requeued: list[JournalRow]


class Journal:
    """The SQLite journal at ``path`` (see the module docstring).

    Raises:
        JournalError: The file cannot be opened as a journal.
    """

    def __init__(self, path: Path):
        self.path = Path(path)
        self._lock = threading.Lock()
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._db = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None)
            mode = self._db.execute("PRAGMA journal_mode=WAL").fetchone()[0]
            if str(mode).lower() != "wal":
                raise JournalError(f"{self.path}: SQLite refused WAL mode (got {mode})")
            self._db.execute("PRAGMA synchronous=FULL")
            self._db.execute("PRAGMA busy_timeout=5000")
            self._db.executescript(_SCHEMA)
            self._db.execute(
                "INSERT OR IGNORE INTO meta (key, value) VALUES ('schema_version', ?)", (str(SCHEMA_VERSION),)
            )
            version = self._db.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()[0]
        except (sqlite3.Error, OSError) as error:
            raise JournalError(f"{self.path}: cannot open the journal ({error})") from None
        if version != str(SCHEMA_VERSION):
            raise JournalError(
                f"{self.path}: journal schema version {version}, this build reads {SCHEMA_VERSION}"
            )

    def close(self) -> None:
        with self._lock:
            self._db.close()

    # -- reads -----------------------------------------------------------------------------

    def _select(self, where: str, parameters: tuple = (), order: str = "") -> list[JournalRow]:
        with self._lock:
            rows = self._db.execute(
                f"SELECT {_COLUMNS} FROM orders WHERE {where} {order}", parameters
            ).fetchall()
        return [_row(values) for values in rows]

    def get(self, order_id: str, order_update_id: int) -> JournalRow | None:
        """The row of exactly this order id and update id."""
        rows = self._select("order_id = ? AND order_update_id = ?", (order_id, order_update_id))
        return rows[0] if rows else None

    def current(self, order_id: str) -> JournalRow | None:
        """The order's current row: its biggest update id that was not replaced."""
        rows = self._select(
            "order_id = ? AND status != 'REPLACED'", (order_id,), "ORDER BY order_update_id DESC LIMIT 1"
        )
        return rows[0] if rows else None

    def latest_update_id(self, order_id: str) -> int | None:
        """The biggest update id the journal holds for ``order_id`` (replaced ones included)."""
        with self._lock:
            value = self._db.execute(
                "SELECT MAX(order_update_id) FROM orders WHERE order_id = ?", (order_id,)
            ).fetchone()[0]
        return value

    def waiting(self) -> list[JournalRow]:
        """Every WAITING order, in run order (priority high first, then sequence)."""
        return self._select("status = 'WAITING'", (), "ORDER BY priority DESC, sequence ASC")

    def rows(self, order_id: str | None = None) -> list[JournalRow]:
        """Every row (of ``order_id``), in acceptance order; for tests and tools."""
        if order_id is None:
            return self._select("1", (), "ORDER BY sequence, order_update_id")
        return self._select("order_id = ?", (order_id,), "ORDER BY order_update_id")

    def counts(self) -> dict[str, int]:
        """Rows per status."""
        with self._lock:
            pairs = self._db.execute("SELECT status, COUNT(*) FROM orders GROUP BY status").fetchall()
        return dict(pairs)

    def next_sequence(self) -> int:
        with self._lock:
            value = self._db.execute("SELECT MAX(sequence) FROM orders").fetchone()[0]
        return 0 if value is None else value + 1

    # -- writes ----------------------------------------------------------------------------

    def accept(
        self,
        *,
        order_id: str,
        order_update_id: int,
        priority: int,
        sequence: int,
        body: str,
        accepted_at: str,
        replaces: int | None = None,
    ) -> None:
        """Writes a newly accepted order (durably) as WAITING; ``replaces`` is the update id of
        the waiting row it supersedes (marked REPLACED in the same transaction).

        Raises:
            TransitionRefused: The replaced row is no longer WAITING.
            JournalError: The write failed (the order must then be REJECTED ``internal``).
        """
        with self._lock:
            try:
                self._db.execute("BEGIN IMMEDIATE")
                if replaces is not None:
                    changed = self._db.execute(
                        "UPDATE orders SET status = 'REPLACED' WHERE order_id = ? AND order_update_id = ? "
                        "AND status = 'WAITING'",
                        (order_id, replaces),
                    ).rowcount
                    if changed != 1:
                        self._db.execute("ROLLBACK")
                        raise TransitionRefused(f"{order_id} update {replaces} is no longer WAITING")
                self._db.execute(
                    f"INSERT INTO orders ({_COLUMNS}) VALUES (?, ?, ?, ?, ?, 'WAITING', 0, 0, '[]', NULL, ?, NULL, NULL)",
                    (order_id, order_update_id, priority, sequence, body, accepted_at),
                )
                self._db.execute("COMMIT")
            except sqlite3.Error as error:
                if self._db.in_transaction:
                    self._db.execute("ROLLBACK")
                raise JournalError(f"{self.path}: cannot write the order ({error})") from None

    def _transition(self, sql: str, parameters: tuple, what: str) -> None:
        with self._lock:
            try:
                changed = self._db.execute(sql, parameters).rowcount
            except sqlite3.Error as error:
                raise JournalError(f"{self.path}: cannot record {what} ({error})") from None
        if changed != 1:
            raise TransitionRefused(what)

    def start(self, order_id: str, order_update_id: int, started_at: str) -> None:
        """WAITING -> RUNNING (attempts + 1).

        Raises:
            TransitionRefused: It is not WAITING.
        """
        self._transition(
            "UPDATE orders SET status = 'RUNNING', attempts = attempts + 1, started_at = ? "
            "WHERE order_id = ? AND order_update_id = ? AND status = 'WAITING'",
            (started_at, order_id, order_update_id),
            f"the start of {order_id} update {order_update_id}",
        )

    def end(
        self,
        order_id: str,
        order_update_id: int,
        status: str,
        *,
        ended_at: str,
        errors: list[dict[str, Any]] | None = None,
        report: dict[str, Any] | None = None,
        from_status: str = "RUNNING",
    ) -> None:
        """``from_status`` (RUNNING, or WAITING for a cancel) -> FINISHED / FAILED / CANCELED.

        Raises:
            TransitionRefused: It is not in ``from_status`` (it ended already).
        """
        if status not in ("FINISHED", "FAILED", "CANCELED"):
            raise ValueError(f"not an end status: {status}")
        self._transition(
            "UPDATE orders SET status = ?, errors = ?, report = ?, ended_at = ? "
            "WHERE order_id = ? AND order_update_id = ? AND status = ?",
            (
                status,
                json.dumps(errors or []),
                None if report is None else json.dumps(report),
                ended_at,
                order_id,
                order_update_id,
                from_status,
            ),
            f"the end ({status}) of {order_id} update {order_update_id}",
        )

    def requeue(self, order_id: str, order_update_id: int) -> None:
        """RUNNING -> WAITING, ``requeued`` + 1 (an interrupted order queued once more)."""
        self._transition(
            "UPDATE orders SET status = 'WAITING', requeued = requeued + 1, started_at = NULL "
            "WHERE order_id = ? AND order_update_id = ? AND status = 'RUNNING'",
            (order_id, order_update_id),
            f"queueing {order_id} update {order_update_id} again",
        )

    def recover(self, *, retries: int, error: dict[str, Any], ended_at: str) -> Recovery:
        """At start-up: each order left RUNNING is queued again while its ``requeued`` is
        below ``retries``, else FAILED with ``error`` (``interrupted_by_restart``)."""
        failed, requeued = [], []
        for row in self._select("status = 'RUNNING'"):
            if row.requeued < retries:
                self.requeue(row.order_id, row.order_update_id)
                requeued.append(self.get(row.order_id, row.order_update_id))
            else:
                self.end(row.order_id, row.order_update_id, "FAILED", ended_at=ended_at, errors=[error])
                failed.append(self.get(row.order_id, row.order_update_id))
        return Recovery(failed=failed, requeued=requeued)
