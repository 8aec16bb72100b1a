"""What the WMS integration tests share: a cell copy on a free port, ``executive serve`` as a
subprocess, orders built from the shipped example, and the journal read back with sqlite3."""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
CELL = ROOT / "cell_configs" / "shelf_035.yaml"
EXAMPLE = ROOT / "cell_configs" / "orders" / "shelf_035_example.json"
START_GUARD_S = 120  # the service imports torch and the skills; more when the machine is busy
RUN_GUARD_S = 300  # a hang guard for one heuristic stow (about 20 s, more on a loaded machine)
ENV = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
PREFIX = "stow/shelf_035/wms/v1"


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def cell_copy(folder: Path, port: int, source: Path = CELL, **wms) -> Path:
    """``source`` (shelf_035.yaml) with its service on ``port`` and its journal in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "catalog").mkdir(exist_ok=True)
    shutil.copyfile(ROOT / "cell_configs" / "catalog" / "objects.yaml", folder / "catalog" / "objects.yaml")
    shutil.copytree(ROOT / "cell_configs" / "demos", folder / "demos", dirs_exist_ok=True)
    data = yaml.safe_load(source.read_text())
    data["wms"] = {
        "endpoints": [f"tcp/127.0.0.1:{port}"],
        "journal_path": str(folder / "journal.sqlite3"),
        **wms,
    }
    path = folder / "shelf_035.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def zenoh_service_cell(folder: Path, port: int, driver_port: int, key_prefix: str) -> Path:
    """shelf_035_zenoh.yaml with its service on ``port`` and its robot driver on ``driver_port``
    under ``key_prefix`` (``executive robot-server`` serves the same file)."""
    cell = cell_copy(folder, port, source=ROOT / "cell_configs" / "shelf_035_zenoh.yaml")
    data = yaml.safe_load(cell.read_text())
    data["backend"]["endpoints"] = [f"tcp/127.0.0.1:{driver_port}"]
    data["backend"]["key_prefix"] = key_prefix
    cell.write_text(yaml.safe_dump(data, sort_keys=False))
    return cell


def wait_for(predicate, what: str, guard_s: float = RUN_GUARD_S):
    """``predicate()``'s first truthy value; fails after ``guard_s`` (a hang guard only)."""
    deadline = time.monotonic() + guard_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.1)
    pytest.fail(f"not within {guard_s} s: {what}")


def order(order_id: str, *, update_id: int = 0, priority: int = 5, **item) -> dict:
    data = json.loads(EXAMPLE.read_text())
    data.update(order_id=order_id, order_update_id=update_id, priority=priority)
    data["item"].update(item)
    return data


def journal_rows(path: Path) -> list[tuple]:
    """``(order_id, order_update_id, status, attempts, requeued, errors)`` per row, read directly."""
    with sqlite3.connect(path) as db:
        return db.execute(
            "SELECT order_id, order_update_id, status, attempts, requeued, errors FROM orders "
            "ORDER BY sequence, order_update_id"
        ).fetchall()


class Serve:
    """``executive serve CELL ARGS`` (or another command line) as a subprocess, killed at teardown."""

    def __init__(self, log: Path, *args: str, command: list[str] | None = None):
        self.log = log
        self.command = command or [sys.executable, "-m", "executive.cli", "serve", *args]
        self.process: subprocess.Popen | None = None

    def start(self) -> Serve:
        self.process = subprocess.Popen(
            self.command, cwd=ROOT, env=ENV, stdout=self.log.open("a"), stderr=subprocess.STDOUT
        )
        return self

    def output(self) -> str:
        return self.log.read_text() if self.log.exists() else ""

    def wait_ready(self, count: int = 1, marker: str = "takes stow orders under") -> None:
        """Waits until the banner has been printed ``count`` times (a restart appends to the log)."""
        deadline = time.monotonic() + START_GUARD_S
        while time.monotonic() < deadline:
            if self.output().count(marker) >= count:
                return
            if self.process.poll() is not None:
                pytest.fail(f"serve exited {self.process.returncode}:\n{self.output()}")
            time.sleep(0.1)
        pytest.fail(f"serve not ready after {START_GUARD_S} s:\n{self.output()}")

    def alive(self) -> bool:
        return self.process is not None and self.process.poll() is None

    def rss_bytes(self) -> int:
        for line in Path(f"/proc/{self.process.pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
        raise AssertionError("no VmRSS")

    def kill(self) -> None:
        if self.alive():
            self.process.send_signal(signal.SIGKILL)
        if self.process is not None:
            self.process.wait(timeout=30)

    def stop(self) -> int:
        self.process.send_signal(signal.SIGTERM)
        return self.process.wait(timeout=120)
