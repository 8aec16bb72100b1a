"""Running the ``executive`` console command as a user would."""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_executive(*args: str, timeout_s: float = 300) -> subprocess.CompletedProcess:
    """Runs ``python -m executive.cli ARGS`` from the repository root and captures output."""
    return subprocess.run(
        [sys.executable, "-m", "executive.cli", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout_s,
        env={**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")},
    )
