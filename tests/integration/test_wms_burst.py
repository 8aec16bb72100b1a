"""200 orders in a burst through the real service (real zenoh on loopback, real SQLite), run
by the FAST FAKE SKILL CHAIN of tests/integration/wms_fast_chain_service.py (*** FAKE: no
simulator ***; the real chain is tested in test_wms_service.py).

Mixed valid and invalid, five priorities: every valid one acknowledged and journaled, every
invalid one REJECTED with a typed reason, executed in priority order (FIFO within a
priority), nothing lost or run twice, the service's RSS growing by under 200 MB, and state
queries answered during the burst within a generous 500 ms (the real latencies are
benchmarks/bench_wms.py's figures).
"""

from __future__ import annotations

import json
import random
import sys
import threading
import time

from executive.wms.client import WmsClient
from executive.wms.layout import WmsKeys
from executive.wms.sessions import client_config
from tests.integration.wms_support import ROOT, Serve, cell_copy, free_port, journal_rows, order

BURST = 200
PRIORITIES = (2, 7, 4, 9, 0)
STATE_QUERY_BOUND_S = 0.5  # generous: a hang guard, not a benchmark
RSS_GROWTH_LIMIT_BYTES = 200 * 1024 * 1024
DRAIN_GUARD_S = 180


def burst_payloads() -> list[tuple[bytes, bool]]:
    """(payload, valid) x BURST: every fifth one invalid, in five different ways."""
    generator = random.Random(26)
    payloads = []
    for index in range(BURST):
        data = order(f"burst-{index:03d}", priority=PRIORITIES[index % len(PRIORITIES)])
        if index % 5 != 4:
            payloads.append((json.dumps(data).encode(), True))
            continue
        kind = (index // 5) % 5
        if kind == 0:
            data["item"]["mass_kg"] = 2.0
            payload = json.dumps(data).encode()
        elif kind == 1:
            payload = json.dumps(data).replace('"length_m": 0.27', '"length_m": NaN', 1).encode()
        elif kind == 2:
            del data["item"]
            payload = json.dumps(data).encode()
        elif kind == 3:
            data["destination"]["bin_id"] = "shelf_999"
            payload = json.dumps(data).encode()
        else:
            payload = bytes(generator.randrange(256) for _ in range(300))
        payloads.append((payload, False))
    return payloads


def test_a_burst_of_200_orders_is_acknowledged_journaled_and_run_in_priority_order(tmp_path):
    port = free_port()
    cell = cell_copy(tmp_path / "cell", port)
    runs = tmp_path / "runs.txt"
    service = Serve(
        tmp_path / "service.log",
        command=[sys.executable, str(ROOT / "tests/integration/wms_fast_chain_service.py"), str(cell)]
        + ["--runs", str(runs), "--paused"],
    ).start()
    try:
        service.wait_ready(marker="fast fake chain service takes stow orders")
        endpoint = f"tcp/127.0.0.1:{port}"
        with (
            WmsClient(client_config([endpoint]), WmsKeys("stow", "shelf_035")) as client,
            WmsClient(client_config([endpoint]), WmsKeys("stow", "shelf_035")) as monitor,
        ):
            monitor.cell_state()
            rss_before = service.rss_bytes()
            latencies: list[float] = []
            bursting = threading.Event()
            bursting.set()

            def query_state() -> None:
                while bursting.is_set():
                    started = time.perf_counter()
                    monitor.cell_state(timeout_s=5.0)
                    latencies.append(time.perf_counter() - started)
                    time.sleep(0.01)

            poller = threading.Thread(target=query_state)
            poller.start()
            acks = []
            try:
                for payload, valid in burst_payloads():
                    acks.append((client.submit(payload), valid))
            finally:
                bursting.clear()
                poller.join(timeout=30)
            assert len(latencies) >= 5
            assert max(latencies) < STATE_QUERY_BOUND_S, f"slowest state query {max(latencies):.3f} s"
            for ack, valid in acks:
                if valid:
                    assert (ack.result, ack.status) == ("ACCEPTED", "WAITING"), ack
                else:
                    assert ack.result == "REJECTED", ack
                    assert ack.errors and all(error.description for error in ack.errors), ack
            rejected_types = {ack.errors[0].error_type for ack, valid in acks if not valid}
            assert rejected_types == {
                "too_heavy",
                "non_finite_number",
                "missing_field",
                "unknown_destination",
                "malformed_json",
            }
            valid_ids = [ack.order_id for ack, valid in acks if valid]
            assert client.cell_state().waiting_count == len(valid_ids) == 160

            client.instant_actions(
                json.dumps(
                    {
                        "header_id": 0,
                        "timestamp": "2026-12-20T10:00:00Z",
                        "version": "1.0.0",
                        "actions": [{"action_id": "go", "action_type": "resume"}],
                    }
                ).encode()
            )
            deadline = time.monotonic() + DRAIN_GUARD_S
            while client.cell_state().finished_count < len(valid_ids):
                assert time.monotonic() < deadline, "the queue did not drain"
                time.sleep(0.2)
            rss_after = service.rss_bytes()
        priority_of = {f"burst-{i:03d}": PRIORITIES[i % len(PRIORITIES)] for i in range(BURST)}
        expected = sorted(valid_ids, key=lambda order_id: (-priority_of[order_id], valid_ids.index(order_id)))
        assert runs.read_text().split() == expected  # priority order, FIFO within one, each once
        rows = journal_rows(tmp_path / "cell" / "journal.sqlite3")
        assert sorted(row[0] for row in rows) == sorted(valid_ids)
        assert {(row[2], row[3]) for row in rows} == {("FINISHED", 1)}
        assert rss_after - rss_before < RSS_GROWTH_LIMIT_BYTES, (rss_before, rss_after)
    finally:
        service.kill()
