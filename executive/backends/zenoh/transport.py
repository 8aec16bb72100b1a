"""Zenoh sessions for the robot protocol, and the executive's side of one call.

Loopback or not, the sessions are explicit: multicast scouting off, the driver a router that
listens on the cell's ``backend.endpoints``, the executive a client that connects there and
never listens. :class:`DriverClient` sends one request and waits for its one reply, within a
timeout; a driver that is gone (no reply, a zenoh timeout, its liveliness token vanished, a
reply that breaks the protocol) is *lost* for good: every later call raises
:class:`DriverLostError` at once, with the reason and the endpoint.

Two losses have names of their own, as the run report gives them: ``robot_offline`` (the
driver's liveliness token vanished, or no queryable answers its keys any more: it exited,
was killed, or the link broke; seen in milliseconds) and ``robot_stalled`` (no new sequence number on the driver's state stream for
``stall_timeout_s`` of wall time: a frozen driver, whose token zenoh keeps alive until its
lease expires). A call in flight when the driver stalls ends at its own timeout with the
stall as its reason.
"""

from __future__ import annotations

import itertools
import json
import logging
import threading
import time
import uuid
from collections.abc import Sequence

import zenoh

from executive.backends.session import UnsupportedCellError
from executive.backends.zenoh.protocol import (
    COMMAND_TIMEOUT_S,
    CONNECT_TIMEOUT_S,
    ENCODING,
    READ_VERBS,
    STATE_RATE_HZ,
    ErrorBody,
    KeyLayout,
    Message,
    ProtocolError,
    Request,
    parse_publication,
    parse_reply,
)

log = logging.getLogger(__name__)

ZENOH_TIMEOUT_PAYLOAD = b"Timeout"  # what zenoh's own timeout reply carries


class DriverUnavailableError(UnsupportedCellError):
    """No robot driver serves the cell at its endpoints (the executive cannot open it)."""


class DriverLostError(RuntimeError):
    """The driver stopped answering (or broke the protocol); the session cannot go on."""


class DriverError(RuntimeError):
    """The driver answered with a typed error (``type`` is a protocol ``ErrorType``)."""

    def __init__(self, verb: str, type_: str, description: str):
        super().__init__(f"{verb}: {type_}: {description}")
        self.verb = verb
        self.type = type_
        self.description = description


def session_config(
    mode: str,
    *,
    listen: Sequence[str] = (),
    connect: Sequence[str] = (),
    connect_timeout_s: float | None = None,
    multicast_scouting: bool = False,
) -> zenoh.Config:
    """A zenoh configuration with nothing implicit: the given endpoints only, multicast
    scouting off unless asked for (NB: zenoh's defaults listen on every interface and scout
    by multicast)."""
    config = zenoh.Config()
    config.insert_json5("mode", json.dumps(mode))
    config.insert_json5("scouting/multicast/enabled", json.dumps(bool(multicast_scouting)))
    config.insert_json5("listen/endpoints", json.dumps(list(listen)))
    config.insert_json5("connect/endpoints", json.dumps(list(connect)))
    if connect_timeout_s is not None:
        config.insert_json5("connect/timeout_ms", json.dumps(int(connect_timeout_s * 1000)))
    return config


class DriverClient:
    """The executive's zenoh session with one cell's driver.

    Args:
        endpoints: The driver's locators (``backend.endpoints``).
        key_prefix: The cell's ``backend.key_prefix``.
        connect_timeout_s: How long opening may wait for the endpoints.
        stall_timeout_s: Wall time without a new state sequence number that makes the driver
            ``robot_stalled`` (watched from :meth:`announce` on).
        multicast_scouting: Let zenoh also find peers by multicast (off: the endpoints only).

    Raises:
        DriverUnavailableError: Nothing answers at the endpoints.
    """

    def __init__(
        self,
        endpoints: Sequence[str],
        key_prefix: str,
        *,
        connect_timeout_s: float = CONNECT_TIMEOUT_S,
        stall_timeout_s: float = 1.5,
        multicast_scouting: bool = False,
        hint: str = "start one with `executive robot-server CELL.yaml --sim`",
    ):
        self.layout = KeyLayout(key_prefix)
        self.hint = hint
        self.endpoints = tuple(endpoints)
        self.tag = uuid.uuid4().hex[:12]  # goal ids from this client: <tag>-<n>, never reused
        self._goal_numbers = itertools.count(1)
        # Counts the calls that may change the driver (all but READ_VERBS): in lockstep,
        # what was read at one generation is what a read would give until the next.
        self.generation = 0
        self._lost: str | None = None
        self._driver_seen = threading.Event()
        self._closed = False
        self._lock = threading.Lock()
        self._token = None
        self.stall_timeout_s = float(stall_timeout_s)
        self.last_sequence: int | None = None  # the newest state sequence number seen
        self._last_new_sequence_s: float | None = None  # time.monotonic() when it arrived
        self._state_watch = None
        self._watchdog: threading.Thread | None = None
        self._bad_publications = 0
        self._long_call = False  # a call with a longer timeout (reset) is in flight
        try:
            self._session = zenoh.open(
                session_config(
                    "client",
                    connect=self.endpoints,
                    connect_timeout_s=connect_timeout_s,
                    multicast_scouting=multicast_scouting,
                )
            )
        except zenoh.ZError as error:
            raise DriverUnavailableError(
                f"backend.endpoints: no zenoh robot driver reachable at {', '.join(self.endpoints)} "
                f"within {connect_timeout_s:g} s ({str(error).split(' at ')[0]}); {hint}"
            ) from None
        self._watch = self._session.liveliness().declare_subscriber(
            self.layout.driver_alive, self._on_liveliness, history=True
        )

    # -- identity ------------------------------------------------------------------------

    def where(self) -> str:
        """``<prefix> at <endpoints>``, for messages."""
        return f"{self.layout.prefix} at {', '.join(self.endpoints)}"

    def next_goal_id(self) -> str:
        return f"{self.tag}-{next(self._goal_numbers)}"

    @property
    def lost(self) -> str | None:
        """Why the driver is lost, or None while it answers."""
        return self._lost

    def wait_for_driver(self, timeout_s: float) -> bool:
        """Whether the driver's liveliness token is (or within ``timeout_s`` becomes) visible."""
        return self._driver_seen.wait(timeout_s)

    def announce(self) -> None:
        """Declares the executive's liveliness token (once the driver has answered) and starts
        watching the driver's state stream for a stall."""
        if self._token is None:
            self._token = self._session.liveliness().declare_token(self.layout.executive_alive)
        if self._state_watch is None:
            self._last_new_sequence_s = time.monotonic()
            self._state_watch = self._session.declare_subscriber(self.layout.state, self._on_state)
            self._watchdog = threading.Thread(
                target=self._watch_for_stall, name="driver-stall-watch", daemon=True
            )
            self._watchdog.start()

    def _on_state(self, sample: zenoh.Sample) -> None:
        try:
            publication = parse_publication(sample.payload.to_bytes())
        except ProtocolError as error:
            self._bad_publications += 1
            if self._bad_publications == 1:  # once: a broken publisher would flood the log
                log.warning("ignored a state publication that breaks the protocol: %s", error)
            return
        if self.last_sequence is None or publication.sequence != self.last_sequence:
            self.last_sequence = publication.sequence
            self._last_new_sequence_s = time.monotonic()

    def _watch_for_stall(self) -> None:
        period_s = 1.0 / STATE_RATE_HZ
        while not self._closed and self._lost is None:
            time.sleep(period_s)
            if self._long_call:
                continue
            silent_s = time.monotonic() - (self._last_new_sequence_s or time.monotonic())
            if silent_s > self.stall_timeout_s and self._lost is None and not self._closed:
                self._lost = (
                    f"robot driver lost (robot_stalled): no new state from the driver for {silent_s:.1f} s "
                    f"(last sequence {self.last_sequence}; stall_timeout_s {self.stall_timeout_s:g}) "
                    f"({self.where()})"
                )
                log.error("%s", self._lost)

    # -- calls ---------------------------------------------------------------------------

    def call(self, verb: str, request: Request, *, timeout_s: float = COMMAND_TIMEOUT_S) -> Message:
        """Sends ``request`` to ``verb`` and returns the validated result.

        Raises:
            DriverError: The driver refused it with a typed error.
            DriverLostError: No (valid) reply within ``timeout_s``, or lost before.
        """
        with self._lock:  # one request in flight: replies are matched to their call
            if self._lost is not None:
                raise DriverLostError(self._lost)
            if self._closed:
                raise DriverLostError(f"the session with the robot driver ({self.where()}) is closed")
            key = self.layout.command(verb)
            if verb not in READ_VERBS:
                self.generation += 1  # whatever the outcome, the driver may have changed
            # NB: a reset rebuilds the simulator, seconds in native code that may hold the
            # driver's interpreter: its own timeout judges it, not the stall watch.
            self._long_call = timeout_s > COMMAND_TIMEOUT_S
            try:
                return self._call(verb, key, request, timeout_s)
            finally:
                if self._long_call:
                    self._last_new_sequence_s = time.monotonic()
                    self._long_call = False

    def _call(self, verb: str, key: str, request: Request, timeout_s: float) -> Message:
        """One request and its reply (under the call lock)."""
        try:
            replies = list(
                self._session.get(
                    key,
                    # NB: optional fields left out when unset (a reset without objects is the
                    # body a driver of before them reads)
                    payload=request.model_dump_json(exclude_none=True),
                    encoding=ENCODING,
                    timeout=timeout_s,
                    consolidation=zenoh.ConsolidationMode.NONE,
                )
            )
        except zenoh.ZError as error:
            raise self._lose(f"{verb} failed in zenoh: {error}") from None
        if not replies:
            # No queryable matches the key any more: the driver's process or link is gone (its
            # liveliness token's withdrawal may still be on its way).
            raise self._lose(f"nothing answered {verb} on {key}", "robot_offline")
        if len(replies) > 1:
            raise self._lose(f"{len(replies)} drivers answered {verb} on {key}; exactly one may serve a cell")
        reply = replies[0]
        sample = reply.ok if reply.ok is not None else reply.err
        payload = sample.payload.to_bytes()
        if reply.ok is None and payload == ZENOH_TIMEOUT_PAYLOAD:
            raise self._lose(f"no reply to {verb} within {timeout_s:g} s")
        try:
            parsed = parse_reply(verb, payload)
        except ProtocolError as error:
            raise self._lose(f"its reply broke the protocol: {error}") from None
        if isinstance(parsed, ErrorBody):
            raise DriverError(verb, parsed.type, parsed.description)
        if reply.ok is None:
            raise self._lose(f"its error reply to {verb} carried a result")
        return parsed

    def _lose(self, reason: str, kind: str | None = None) -> DriverLostError:
        """Marks the driver lost for good (the first reason stays); ``kind`` names the loss."""
        if self._lost is None:
            named = f" ({kind})" if kind else ""
            self._lost = f"robot driver lost{named}: {reason} ({self.where()})"
            log.error("%s", self._lost)
        return DriverLostError(self._lost)

    def _on_liveliness(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            self._driver_seen.set()
        elif self._lost is None and not self._closed:
            self._lost = (
                f"robot driver lost (robot_offline): its liveliness token {sample.key_expr} vanished "
                f"(the driver stopped, or the link broke) ({self.where()})"
            )
            log.error("%s", self._lost)

    # -- lifecycle -----------------------------------------------------------------------

    def close(self) -> None:
        """Withdraws the executive's token and closes the zenoh session (idempotent)."""
        if self._closed:
            return
        self._closed = True
        for entity in (self._token, self._watch, self._state_watch):
            if entity is not None:
                try:
                    entity.undeclare()
                except zenoh.ZError:
                    pass
        self._session.close()
