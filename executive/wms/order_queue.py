"""The queue of waiting orders: priority 0-9, higher first; FIFO within a priority.

FIFO is by the order's acceptance sequence (:attr:`executive.wms.journal.JournalRow.sequence`):
an update that replaces a waiting order keeps the place its order first took, with the
update's priority. Kept as a sorted list (``bisect``): inserting, removing and reading the
head are a memmove of the list at worst, and the run order is the list itself.
Not thread-safe: the service holds its lock around every call.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass


@dataclass(frozen=True, order=True)
class QueuedOrder:
    """One waiting order; instances sort in run order."""

    negative_priority: int
    sequence: int
    order_id: str
    order_update_id: int

    @property
    def priority(self) -> int:
        return -self.negative_priority


class OrderQueue:
    """Waiting orders in run order (see the module docstring)."""

    def __init__(self) -> None:
        self._entries: list[QueuedOrder] = []
        self._by_id: dict[str, QueuedOrder] = {}

    def __len__(self) -> int:
        return len(self._entries)

    def __contains__(self, order_id: str) -> bool:
        return order_id in self._by_id

    def push(self, order_id: str, order_update_id: int, priority: int, sequence: int) -> None:
        """Queues an order (replacing the entry of the same order id, if any).

        Raises:
            ValueError: ``priority`` outside 0-9.
        """
        if not 0 <= priority <= 9:
            raise ValueError(f"priority must lie within 0-9 (got {priority})")
        self.remove(order_id)
        entry = QueuedOrder(-priority, sequence, order_id, order_update_id)
        bisect.insort(self._entries, entry)
        self._by_id[order_id] = entry

    def remove(self, order_id: str) -> QueuedOrder | None:
        """Takes ``order_id`` out of the queue; its entry, or None if it was not queued."""
        entry = self._by_id.pop(order_id, None)
        if entry is not None:
            index = bisect.bisect_left(self._entries, entry)
            del self._entries[index]
        return entry

    def pop(self) -> QueuedOrder | None:
        """The next order to run, taken out of the queue; None when empty."""
        if not self._entries:
            return None
        entry = self._entries.pop(0)
        del self._by_id[entry.order_id]
        return entry

    def entry(self, order_id: str) -> QueuedOrder | None:
        return self._by_id.get(order_id)

    def in_run_order(self, limit: int | None = None) -> list[QueuedOrder]:
        """The waiting orders in the order they will run (the first ``limit``)."""
        return list(self._entries if limit is None else self._entries[:limit])
