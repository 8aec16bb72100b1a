"""A rollout pool's worker processes end with it, and with the process that started it.

No model here: the workers' scoring is tested against the planning process bit for bit in
``tests/sim/test_rollout_pool.py``. These check that no worker outlives its pool, under
both start methods, including when the planning process is killed outright.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from models.planning.rollout_pool import RolloutPool, available_cores

ORPHAN_SCRIPT = """
import os, signal, sys
from models.planning.rollout_pool import RolloutPool, available_cores
pool = RolloutPool(2, start_method=sys.argv[1])
pool.wait_ready()
print(" ".join(str(p.pid) for p in pool._processes), flush=True)
os.kill(os.getpid(), signal.SIGKILL)  # no atexit, no finaliser: only end-of-file tells the workers
"""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as stat:  # a zombie waits for its parent's wait, not for us
        return stat.read().split()[2] != "Z"


@pytest.mark.parametrize("start_method", ["fork", "spawn"])
def test_closing_a_pool_ends_its_workers(start_method):
    with RolloutPool(2, start_method=start_method) as pool:
        pool.wait_ready()
        processes = list(pool._processes)
        assert all(process.is_alive() for process in processes)
    assert pool.closed
    assert not any(process.is_alive() for process in processes)
    pool.close()  # idempotent


@pytest.mark.parametrize("start_method", ["fork", "spawn"])
def test_workers_end_when_the_planning_process_is_killed(start_method):
    planning = subprocess.Popen(
        [sys.executable, "-c", ORPHAN_SCRIPT, start_method],
        stdout=subprocess.PIPE,
        text=True,
        cwd=os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))),
    )
    line = planning.stdout.readline()  # not to end-of-file: orphaned workers would hold it open
    assert planning.wait(timeout=120) == -signal.SIGKILL
    planning.stdout.close()
    pids = [int(pid) for pid in line.split()]
    assert len(pids) == 2
    deadline = time.monotonic() + 10
    while any(_alive(pid) for pid in pids) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(_alive(pid) for pid in pids), "a worker outlived the planning process"


def test_a_pool_refuses_nonsense_sizes():
    with pytest.raises(ValueError, match="workers >= 1"):
        RolloutPool(0)


def test_more_workers_than_cores_is_allowed_but_named(caplog):
    with caplog.at_level("WARNING", logger="models.planning.rollout_pool"):
        with RolloutPool(available_cores() + 1, start_method="fork") as pool:
            pool.wait_ready()
    assert any("share cores" in record.getMessage() for record in caplog.records)
