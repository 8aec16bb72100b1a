"""The WMS protocol's key expressions (docs/wms.md), version 1.

One cell lives under ``P = <wms.key_prefix>/<cell_id>/wms/v1``::

    P/order                 orders: a get (the reply is the OrderAck) or a put (the ack is
                            published on P/ack)
    P/instantActions        instant actions: a get (the reply is the InstantActionsAck) or a put
                            (the ack is published on P/ack)
    P/ack                   acks of puts (OrderAck, InstantActionsAck)
    P/state                 the CellState: published on every change and every heartbeat;
                            a get answers the current one
    P/state/<order_id>      an OrderState: published on every change of that order; a get
                            answers the order's current state (any order the journal holds)
    P/alive                 the service's liveliness token (declared last)
"""

from __future__ import annotations

from dataclasses import dataclass

WMS_PROTOCOL_MAJOR = 1


@dataclass(frozen=True)
class WmsKeys:
    """The key expressions of one cell's WMS service.

    Attributes:
        key_prefix: ``wms.key_prefix`` (default ``stow``).
        cell_id: The cell's id (the bin id orders name).
    """

    key_prefix: str
    cell_id: str

    @property
    def root(self) -> str:
        return f"{self.key_prefix}/{self.cell_id}/wms/v{WMS_PROTOCOL_MAJOR}"

    @property
    def order(self) -> str:
        return f"{self.root}/order"

    @property
    def instant_actions(self) -> str:
        return f"{self.root}/instantActions"

    @property
    def ack(self) -> str:
        return f"{self.root}/ack"

    @property
    def state(self) -> str:
        return f"{self.root}/state"

    @property
    def state_queries(self) -> str:
        """``P/state/**``: the service's state queryable (the cell's and every order's)."""
        return f"{self.root}/state/**"

    def order_state(self, order_id: str) -> str:
        return f"{self.root}/state/{order_id}"

    @property
    def alive(self) -> str:
        return f"{self.root}/alive"

    def order_id_of(self, key: str) -> str | None:
        """The order id of a ``P/state/<order_id>`` key; None for ``P/state`` itself."""
        prefix = f"{self.state}/"
        return key[len(prefix) :] if key.startswith(prefix) else None
