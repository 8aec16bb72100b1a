"""The stow-order service: a warehouse management system's orders over zenoh (docs/wms.md).

``messages`` (the wire format), ``layout`` (key expressions), ``validation`` (an order
against the cell and the robot's limits), ``journal`` (SQLite, WAL), ``order_queue``
(priority, FIFO within a priority), ``execution`` (an order through the behavior tree),
``service`` (``executive serve``), ``client`` (``executive wms submit / watch``),
``sessions`` (zenoh configurations) and ``schemas`` (the JSON Schemas beside docs/wms.md).
"""
