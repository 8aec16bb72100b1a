"""Garbage on every key the WMS service subscribes to or answers (order, instantActions, as
puts and as gets): random bytes, a 10 MB payload, wrong JSON types, NaN. Each is REJECTED
with a typed error (the put's on P/ack), logged, and the service keeps running and
accepting valid orders. Real ``executive serve`` (paused: nothing runs), real zenoh."""

from __future__ import annotations

import json
import random
import time

import zenoh

from executive.wms.messages import InstantActionsAck, OrderAck
from executive.wms.sessions import client_config
from tests.integration.wms_support import PREFIX, Serve, cell_copy, free_port, journal_rows, order

GARBAGE = {
    "random bytes": bytes(random.Random(5).randrange(256) for _ in range(512)),
    "10 MB": b"{" + b" " * (10 * 1024 * 1024) + b"}",
    "a list": b"[1, 2, 3]",
    "a number": b"42",
    "a header of wrong types": b'{"header_id": "0", "timestamp": 5, "version": true}',
    "NaN": b'{"header_id": NaN, "timestamp": "2026-12-20T10:00:00Z", "version": "1.0.0"}',
    "empty": b"",
}
EXPECTED = {
    "random bytes": {"malformed_json"},
    "10 MB": {"payload_too_large"},
    "a list": {"wrong_type"},
    "a number": {"wrong_type"},
    "a header of wrong types": {"wrong_type"},
    "NaN": {"non_finite_number"},
    "empty": {"malformed_json"},
}


def test_garbage_on_every_subscribed_key_is_rejected_logged_and_survived(tmp_path):
    port = free_port()
    cell = cell_copy(tmp_path / "cell", port)
    serve = Serve(tmp_path / "serve.log", str(cell), "--heuristic", "--paused").start()
    try:
        serve.wait_ready()
        acks: list[bytes] = []
        with zenoh.open(client_config([f"tcp/127.0.0.1:{port}"])) as session:
            session.declare_subscriber(f"{PREFIX}/ack", lambda sample: acks.append(sample.payload.to_bytes()))
            time.sleep(0.3)
            for key, model in (("order", OrderAck), ("instantActions", InstantActionsAck)):
                for name, payload in GARBAGE.items():
                    replies = list(
                        session.get(
                            f"{PREFIX}/{key}",
                            payload=payload,
                            timeout=30,
                            consolidation=zenoh.ConsolidationMode.NONE,
                        )
                    )
                    assert len(replies) == 1 and replies[0].ok is not None, (key, name)
                    answer = model.model_validate_json(replies[0].ok.payload.to_bytes())
                    assert EXPECTED[name] <= {error.error_type for error in answer.errors}, (
                        key,
                        name,
                        answer,
                    )
                    if model is OrderAck:
                        assert answer.result == "REJECTED"
                    session.put(f"{PREFIX}/{key}", payload)
            deadline = time.monotonic() + 30
            while len(acks) < 2 * len(GARBAGE) and time.monotonic() < deadline:
                time.sleep(0.05)
            assert len(acks) == 2 * len(GARBAGE)
            assert all(b'"errors":[{' in ack for ack in acks)
            valid = list(
                session.get(
                    f"{PREFIX}/order",
                    payload=json.dumps(order("after-garbage")).encode(),
                    timeout=30,
                    consolidation=zenoh.ConsolidationMode.NONE,
                )
            )
            assert OrderAck.model_validate_json(valid[0].ok.payload.to_bytes()).result == "ACCEPTED"
        assert serve.alive()
        log = serve.output()
        assert log.count("order REJECTED") == 2 * len(GARBAGE)
        assert log.count("instant actions REJECTED") == 2 * len(GARBAGE)
        assert "Traceback" not in log
        assert [row[0] for row in journal_rows(tmp_path / "cell" / "journal.sqlite3")] == ["after-garbage"]
        assert serve.stop() == 143
    finally:
        serve.kill()
