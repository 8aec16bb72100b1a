"""The WMS service with a FAST FAKE SKILL CHAIN, for the burst test and benchmarks/bench_wms.py.

*** FAKE: no simulator, no tree, no robot. *** Each order "runs" by reporting the three
steps of shelf_035 (sweep, push, transport) and sleeping ``--step-s`` between them, then
FINISHED with a report marked ``fake``. Everything else is the real service: real zenoh
sessions on loopback, the real SQLite journal, the real queue and validation. It exists so
a queue of hundreds of orders drains in seconds; the real chain is tested in
tests/integration/test_wms_service.py. Each run is appended to ``--runs`` (one order id a
line), so a test can check the execution order and that nothing ran twice.

    python tests/integration/wms_fast_chain_service.py CELL.yaml --runs FILE [--paused]
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from executive.config.loading import load_cell  # noqa: E402
from executive.wms.execution import RunOutcome  # noqa: E402
from executive.wms.service import WmsService  # noqa: E402
from executive.wms.sessions import service_config  # noqa: E402

FAKE_MARK = "FAST FAKE SKILL CHAIN (test only): no simulator ran"


class FastFakeChain:
    """*** FAKE *** skill chain: reports the steps, sleeps, finishes (see the module docstring)."""

    def __init__(self, runs: Path, step_s: float):
        self.runs = runs.open("a", buffering=1)
        self.step_s = step_s

    def run(self, order, stop, on_step):
        self.runs.write(order.order_id + "\n")
        for skill in ("sweep", "push", "transport"):
            on_step(f"executing {skill} (fake)")
            if stop.wait(self.step_s):
                return RunOutcome("FAILED", interrupted=True)
        report = {
            "fake": FAKE_MARK,
            "success": True,
            "cell": order.destination.bin_id,
            "steps": [],
            "objects": [],
        }
        return RunOutcome("FINISHED", report)

    def close(self):
        self.runs.close()


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("cell", type=Path)
    parser.add_argument("--runs", type=Path, required=True)
    parser.add_argument("--journal", type=Path)
    parser.add_argument("--paused", action="store_true")
    parser.add_argument("--step-s", type=float, default=0.002)
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING, stream=sys.stderr)
    cell = load_cell(args.cell)
    journal = args.journal or Path(cell.config.wms.journal_path)
    service = WmsService(
        cell,
        FastFakeChain(args.runs, args.step_s),
        zenoh_config=service_config(cell.config.wms),
        journal_path=journal,
        start_paused=args.paused,
    )
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    service.start()
    print(f"fast fake chain service takes stow orders under {service.keys.root}", flush=True)
    started = time.monotonic()
    while not stop.wait(0.5):
        pass
    service.close()
    print(f"stopped after {time.monotonic() - started:.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
