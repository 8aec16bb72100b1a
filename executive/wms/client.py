"""A WMS client over zenoh: send an order or instant actions, read and follow state.

What ``executive wms submit / watch`` use, and what docs/wms.md describes with plain zenoh
calls: an order is a get on ``P/order`` whose one reply is the :class:`OrderAck`; states are
read with a get on ``P/state`` or ``P/state/<order_id>`` and followed with a subscriber on
``P/state/<order_id>`` (subscribed before the order is sent, so no change is missed; a get
after the ack covers an order that already ran). The service's liveliness token ``P/alive``
says whether it is there.

Lifecycle: ``WmsClient(config, keys)`` opens a zenoh session (:class:`WmsUnavailable` if
it cannot); :meth:`close` (or ``with``) closes it.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable

import zenoh

from executive.wms.layout import WmsKeys
from executive.wms.messages import (
    ENCODING,
    TERMINAL_STATUSES,
    CellState,
    InstantActionsAck,
    OrderAck,
    OrderState,
)

ACK_TIMEOUT_S = 10.0  # an ack comes back at once: the journal write is milliseconds
RECHECK_PERIOD_S = 2.0  # while following, ask for the order's state when nothing arrived for this long


class WmsUnavailable(RuntimeError):
    """No WMS service answers (or the zenoh session cannot open)."""


class ServiceGone(RuntimeError):
    """The service's liveliness token vanished while an order was being followed."""


class WmsClient:
    """One zenoh session with a cell's WMS service (see the module docstring).

    Args:
        config: The client's zenoh configuration (:func:`executive.wms.sessions.client_config`).
        keys: The cell's key expressions.
        where: The endpoints, for messages.
    """

    def __init__(self, config: zenoh.Config, keys: WmsKeys, *, where: str = ""):
        self.keys = keys
        self.where = where
        try:
            self._session = zenoh.open(config)
        except zenoh.ZError as error:
            raise WmsUnavailable(
                f"no WMS service reachable at {where or 'the configured endpoints'} "
                f"({str(error).split(' at ')[0].strip()}); is `executive serve CELL.yaml` running there?"
            ) from None
        self._alive = threading.Event()
        self._seen_alive = threading.Event()
        self._alive_watch = self._session.liveliness().declare_subscriber(
            keys.alive, self._on_alive, history=True
        )

    def close(self) -> None:
        self._alive_watch.undeclare()
        self._session.close()

    def __enter__(self) -> WmsClient:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def _on_alive(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            self._alive.set()
            self._seen_alive.set()
        else:
            self._alive.clear()

    def wait_for_service(self, timeout_s: float) -> bool:
        """Whether the service's token is (or appears within ``timeout_s``)."""
        return self._seen_alive.wait(timeout_s)

    def _get(self, key: str, payload: bytes | None, timeout_s: float) -> list[zenoh.Reply]:
        kwargs = {"timeout": timeout_s, "consolidation": zenoh.ConsolidationMode.NONE}
        if payload is not None:
            kwargs["payload"] = payload
            kwargs["encoding"] = ENCODING
        return list(self._session.get(key, **kwargs))

    def _one(self, key: str, payload: bytes | None, timeout_s: float) -> bytes:
        replies = self._get(key, payload, timeout_s)
        for reply in replies:
            if reply.ok is not None:
                return reply.ok.payload.to_bytes()
        if replies and replies[0].err is not None:
            text = replies[0].err.payload.to_string()
            if text == "Timeout":
                raise WmsUnavailable(f"no answer on {key} within {timeout_s:g} s")
            raise WmsUnavailable(f"{key} answered an error: {text[:300]}")
        raise WmsUnavailable(
            f"no WMS service answers on {key}{' at ' + self.where if self.where else ''} "
            "(is `executive serve CELL.yaml` running there?)"
        )

    def submit(self, payload: bytes, timeout_s: float = ACK_TIMEOUT_S) -> OrderAck:
        """Sends an order (its JSON as it is) and returns the service's ack.

        Raises:
            WmsUnavailable: No service answered.
        """
        return OrderAck.model_validate_json(self._one(self.keys.order, payload, timeout_s))

    def instant_actions(self, payload: bytes, timeout_s: float = ACK_TIMEOUT_S) -> InstantActionsAck:
        """Sends instant actions (their JSON as it is) and returns the service's ack."""
        return InstantActionsAck.model_validate_json(self._one(self.keys.instant_actions, payload, timeout_s))

    def cell_state(self, timeout_s: float = ACK_TIMEOUT_S) -> CellState:
        """The cell's current state (a get on ``P/state``)."""
        return CellState.model_validate_json(self._one(self.keys.state, None, timeout_s))

    def order_state(self, order_id: str, timeout_s: float = ACK_TIMEOUT_S) -> OrderState | None:
        """The order's current state; None where the service holds no such order."""
        replies = self._get(self.keys.order_state(order_id), None, timeout_s)
        for reply in replies:
            if reply.ok is not None:
                return OrderState.model_validate_json(reply.ok.payload.to_bytes())
        for reply in replies:
            if reply.err is not None and b"unknown_order" in reply.err.payload.to_bytes():
                return None
        raise WmsUnavailable(f"no answer on {self.keys.order_state(order_id)} within {timeout_s:g} s")

    def subscribe(self, key: str, callback: Callable[[zenoh.Sample], None]):
        """A subscriber on ``key`` (undeclare it, or close the client)."""
        return self._session.declare_subscriber(key, callback)

    def follow(
        self,
        order_id: str,
        on_state: Callable[[OrderState], None],
        *,
        started: Callable[[], None] | None = None,
        timeout_s: float | None = None,
    ) -> OrderState:
        """Follows ``order_id`` until it ends: ``on_state`` gets each new state.

        Args:
            started: Called once the subscriber is declared (send the order then).
            timeout_s: Give up after this long (None: wait as long as it takes).

        Returns:
            Its final state (FINISHED, FAILED or CANCELED).

        Raises:
            ServiceGone: The service's token vanished while the order had not ended.
            TimeoutError: ``timeout_s`` passed.
        """
        arrived: queue.Queue[OrderState] = queue.Queue()

        def receive(sample: zenoh.Sample) -> None:
            try:
                arrived.put(OrderState.model_validate_json(sample.payload.to_bytes()))
            except ValueError:
                pass

        subscriber = self._session.declare_subscriber(self.keys.order_state(order_id), receive)
        try:
            if started is not None:
                started()
            deadline = None if timeout_s is None else time.monotonic() + timeout_s
            last = None
            quiet_since = time.monotonic()
            asked = False
            while True:
                try:
                    state = arrived.get(timeout=0.25)
                except queue.Empty:
                    state = None
                    if not asked or time.monotonic() - quiet_since > RECHECK_PERIOD_S:
                        asked = True
                        quiet_since = time.monotonic()
                        if self._seen_alive.is_set() and not self._alive.is_set():
                            raise ServiceGone(
                                f"the WMS service went away (its liveliness token {self.keys.alive} vanished) "
                                f"before {order_id} ended"
                                + (f" (last seen {last.status})" if last is not None else "")
                            ) from None
                        try:
                            state = self.order_state(order_id, timeout_s=5.0)
                        except WmsUnavailable:
                            state = None
                if state is not None:
                    quiet_since = time.monotonic()
                    if last is None or (state.status, state.step, state.order_update_id) != (
                        last.status,
                        last.step,
                        last.order_update_id,
                    ):
                        on_state(state)
                    last = state
                    if state.status in TERMINAL_STATUSES:
                        return state
                if deadline is not None and time.monotonic() > deadline:
                    raise TimeoutError(f"{order_id} did not end within {timeout_s:g} s")
        finally:
            subscriber.undeclare()

    def discover_cells(self, key_prefix: str, timeout_s: float = 2.0) -> list[str]:
        """The cell ids of the WMS services reachable under ``key_prefix`` (their tokens)."""
        cells = set()
        for reply in self._session.liveliness().get(f"{key_prefix}/*/wms/v1/alive", timeout=timeout_s):
            if reply.ok is not None:
                parts = str(reply.ok.key_expr).split("/")
                cells.add(parts[-4])
        return sorted(cells)
