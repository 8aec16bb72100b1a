"""Running the ``executive`` console command as a user would."""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


# A hang guard only: a heuristic run with video took over 300 s of wall time at load 6 on
# 2 cores (other trainings beside the suite); nothing is judged by wall time.
HANG_GUARD_S = 900


def run_executive(*args: str, timeout_s: float = HANG_GUARD_S) -> subprocess.CompletedProcess:
    """Runs ``python -m executive.cli ARGS`` from the repository root and captures output."""
    return subprocess.run(
        [sys.executable, "-m", "executive.cli", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout_s,
        env={**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")},
    )
