"""The robot reached over eclipse-zenoh: the protocol, the driver side, the executive side.

- :mod:`.protocol`: the versioned key layout under ``backend.key_prefix`` and the messages.
- :mod:`.transport`: zenoh sessions (explicit endpoints, no multicast) and one call.
- :mod:`.robot`, :mod:`.session`: the executive's :class:`~skills.robot.Robot` and
  :class:`~executive.backends.session.CellSession` over the protocol (no simulator here).
- :mod:`.server`: the driver side, serving a cell session's robot (``executive robot-server``).

Only the composition root (:mod:`executive.cell.open`) and the robot-server command import
this package; it never imports the simulator backend (``make lint``). docs/zenoh-robot.md
describes the protocol.
"""
