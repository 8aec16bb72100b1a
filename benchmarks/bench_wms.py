"""Figures of the stow-order service (executive/wms): acks per second, ack latency, state-query
latency under a burst, recovery time after kill -9, the longest queue tested and its memory.

The service is the real one (real zenoh on loopback, the real SQLite journal, synchronous=FULL)
run by the FAST FAKE SKILL CHAIN of tests/integration/wms_fast_chain_service.py (*** FAKE: no
simulator ***), paused while orders arrive so the queue grows to the burst's length.

    .venv/bin/python benchmarks/bench_wms.py [--orders 2000]
"""

from __future__ import annotations

import argparse
import json
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from executive.wms.client import WmsClient  # noqa: E402
from executive.wms.layout import WmsKeys  # noqa: E402
from executive.wms.sessions import client_config  # noqa: E402
from tests.integration.wms_support import cell_copy, free_port, order  # noqa: E402

KEYS = WmsKeys("stow", "shelf_035")


def start(cell: Path, folder: Path, *extra: str) -> subprocess.Popen:
    log = (folder / "service.log").open("a")
    process = subprocess.Popen(
        [sys.executable, str(ROOT / "tests/integration/wms_fast_chain_service.py"), str(cell)]
        + ["--runs", str(folder / "runs.txt"), *extra],
        cwd=ROOT,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    return process


def wait_answering(endpoint: str, guard_s: float = 120.0):
    deadline = time.monotonic() + guard_s
    while time.monotonic() < deadline:
        try:
            with WmsClient(client_config([endpoint]), KEYS) as client:
                return client.cell_state(timeout_s=2.0)
        except Exception:
            time.sleep(0.02)
    raise SystemExit("the service did not answer")


def rss_mib(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def percentile(values: list[float], fraction: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(fraction * (len(ordered) - 1))))]


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--orders", type=int, default=2000, help="orders in the burst (the longest queue)")
    args = parser.parse_args()
    folder = Path(tempfile.mkdtemp(prefix="bench_wms_"))
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    cell = cell_copy(folder / "cell", port)
    service = start(cell, folder, "--paused")
    try:
        wait_answering(endpoint)
        rss_start = rss_mib(service.pid)
        payloads = [json.dumps(order(f"bench-{i:05d}", priority=i % 10)).encode() for i in range(args.orders)]
        ack_s: list[float] = []
        query_s: list[float] = []
        bursting = threading.Event()
        bursting.set()
        with (
            WmsClient(client_config([endpoint]), KEYS) as client,
            WmsClient(client_config([endpoint]), KEYS) as monitor,
        ):

            def poll() -> None:
                while bursting.is_set():
                    began = time.perf_counter()
                    monitor.cell_state(timeout_s=10.0)
                    query_s.append(time.perf_counter() - began)
                    time.sleep(0.005)

            poller = threading.Thread(target=poll)
            poller.start()
            began = time.perf_counter()
            for payload in payloads:
                sent = time.perf_counter()
                ack = client.submit(payload)
                ack_s.append(time.perf_counter() - sent)
                assert ack.result == "ACCEPTED", ack
            burst_s = time.perf_counter() - began
            bursting.clear()
            poller.join()
            queued = client.cell_state().waiting_count
        rss_queue = rss_mib(service.pid)

        # kill -9 with the queue full and one order running (a slow fake step holds it RUNNING)
        service.kill()
        service.wait()
        service = start(cell, folder, "--step-s", "30")
        wait_answering(endpoint)
        with WmsClient(client_config([endpoint]), KEYS) as client:
            deadline = time.monotonic() + 30
            while client.cell_state().running is None and time.monotonic() < deadline:
                time.sleep(0.05)
        service.send_signal(signal.SIGKILL)
        service.wait()
        began = time.perf_counter()
        service = start(cell, folder, "--paused")
        state = wait_answering(endpoint)
        recovery_s = time.perf_counter() - began
    finally:
        service.kill()
        service.wait()
    print(f"orders in the burst (longest queue tested): {queued}")
    print(
        f"orders acknowledged per second: {len(ack_s) / burst_s:.0f} (sequential gets, each journaled with fsync)"
    )
    print(
        f"ack latency: median {statistics.median(ack_s) * 1000:.2f} ms, p99 {percentile(ack_s, 0.99) * 1000:.2f} ms, "
        f"max {max(ack_s) * 1000:.1f} ms"
    )
    print(
        f"state-query latency under the burst ({len(query_s)} queries): median "
        f"{statistics.median(query_s) * 1000:.2f} ms, p99 {percentile(query_s, 0.99) * 1000:.2f} ms, "
        f"max {max(query_s) * 1000:.1f} ms"
    )
    print(
        f"service memory: {rss_start:.0f} MiB RSS idle, {rss_queue:.0f} MiB with {queued} orders queued "
        f"(+{rss_queue - rss_start:.0f} MiB)"
    )
    print(
        f"recovery after kill -9 ({state.waiting_count} waiting, 1 running): {recovery_s:.2f} s from the new "
        f"process's start to its first state answer (interpreter, imports, journal recovery, zenoh); "
        f"failed_count {state.failed_count}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
