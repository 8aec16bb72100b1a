"""``executive run`` stopped by a signal, as a user's Ctrl-C or a supervisor's SIGTERM stops it:
the exit code a shell expects, the report written and marked interrupted, the log ended."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

from tests.cli_helpers import ROOT

CELL = "cell_configs/shelf_035.yaml"
HANG_GUARD_S = 30.0  # generous: the promise is 2 s, a loaded machine is slower


def _run_and_signal(args: list[str], marker: str, signum: int, *, delay_s: float) -> tuple[int, float, str]:
    """Starts ``executive run ARGS``, sends ``signum`` ``delay_s`` after the line with
    ``marker``; returns the exit code, the seconds from the signal to the exit, the output."""
    process = subprocess.Popen(
        [sys.executable, "-u", "-m", "executive.cli", "run", CELL, *args],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env={**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")},
    )
    lines = []
    try:
        for line in process.stdout:
            lines.append(line)
            if marker in line:
                break
        else:
            raise AssertionError(f"{marker!r} never appeared:\n{''.join(lines)}")
        time.sleep(delay_s)
        process.send_signal(signum)
        sent = time.monotonic()
        lines.append(process.stdout.read())  # until the process closes it (exits)
        code = process.wait(timeout=HANG_GUARD_S)
        elapsed_s = time.monotonic() - sent
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    return code, elapsed_s, "".join(lines)


def _log(path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def test_ctrl_c_while_planning_exits_130_within_seconds(tmp_path):
    report, log = tmp_path / "run.json", tmp_path / "run.jsonl"
    code, elapsed_s, output = _run_and_signal(
        ["--report", str(report), "--log", str(log)],
        "plan sweep [planner]: RUNNING",
        signal.SIGINT,
        delay_s=1.0,
    )
    print(f"Ctrl-C during planning: {elapsed_s:.2f} s from the signal to the exit")
    assert code == 130, output
    assert elapsed_s < HANG_GUARD_S, output
    assert "rollout worker" not in output  # a deliberate stop is no worker failure
    payload = json.loads(report.read_text())
    assert payload["interrupted"]["node"] == "sweep: plan sweep [planner]"
    assert [step["status"] for step in payload["steps"]] == ["interrupted", "not_run", "not_run"]
    records = _log(log)
    assert (
        records[-1]["event"] == "end" and records[-1]["interrupted"]["node"] == "sweep: plan sweep [planner]"
    )
    assert sorted(path.name for path in tmp_path.iterdir()) == [
        "run.json",
        "run.jsonl",
    ]  # no temporaries, no locks


def test_sigterm_while_executing_cancels_the_goal_reports_and_exits_143(tmp_path):
    report, log = tmp_path / "trials.json", tmp_path / "run.jsonl"
    code, elapsed_s, output = _run_and_signal(
        ["--heuristic", "--trials", "2", "--report", str(report), "--log", str(log)],
        "sweep: execute sweep (<= 12 s): RUNNING",
        signal.SIGTERM,
        delay_s=0.5,
    )
    print(f"SIGTERM during execution: {elapsed_s:.2f} s from the signal to the exit")
    assert code == 143, output
    payload = json.loads(report.read_text())
    execute = "sweep: execute sweep (<= 12 s)"
    assert next(iter(payload)) == "interrupted"
    assert payload["interrupted"]["seed"] == 0 and payload["interrupted"]["node"] == execute
    assert payload["finished"] == 0 and [trial["seed"] for trial in payload["trials"]] == [0]
    trial = payload["trials"][0]
    assert trial["interrupted"]["node"] == execute
    assert trial["steps"][0]["status"] == "interrupted"
    assert trial["steps"][0]["reason"] == f"interrupted during {execute}"  # the robot goal was cancelled
    records = _log(log)
    assert records[-1]["event"] == "end" and records[-1]["interrupted"]["node"] == execute
    assert "interrupted: seed 0 in sweep: execute sweep" in output
    assert sorted(path.name for path in tmp_path.iterdir()) == ["run.jsonl", "trials.json"]
