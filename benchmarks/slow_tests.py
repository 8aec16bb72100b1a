"""The slow tests: those marked ``slow``, which the default suite leaves out, run and timed.

Usage: .venv/bin/python benchmarks/slow_tests.py [-k EXPRESSION] [--json PATH]

Runs ``pytest -m slow`` (``-k`` narrows it as pytest's own ``-k`` does) with pytest's progress
on the terminal, then prints one line per test (outcome, seconds of wall time: setup, call
and teardown together) and the totals. The tests are claims too costly for every CI run (a
planner against random parameters over ten seeds, a second real stow over zenoh, fuzzing at
full size, RL training on two environment processes); they judge the simulator on its own
clock, so the seconds printed are for planning a run, not a verdict. ``--json`` writes the
same figures with the command and commit. The exit status is pytest's (0: every test passed).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ElementTree
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _outcome(case: ElementTree.Element) -> str:
    for tag in ("failure", "error", "skipped"):
        if case.find(tag) is not None:
            return {"failure": "failed", "error": "error", "skipped": "skipped"}[tag]
    return "passed"


def read_results(junit_xml: Path) -> list[dict[str, object]]:
    """One record per test case of a pytest JUnit file: ``test`` (node id), ``outcome``, ``seconds``."""
    cases = ElementTree.parse(junit_xml).getroot().iter("testcase")
    return [
        {
            "test": f"{case.get('classname', '').replace('.', '/')}.py::{case.get('name')}",
            "outcome": _outcome(case),
            "seconds": round(float(case.get("time", 0.0)), 1),
        }
        for case in cases
    ]


def _commit() -> str | None:
    done = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True)
    return done.stdout.strip() or None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-k", dest="expression", help="pytest -k expression: only the slow tests it selects")
    parser.add_argument("--json", type=Path, help="also write the figures here")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as folder:
        junit = Path(folder) / "slow.xml"
        command = [sys.executable, "-m", "pytest", "-m", "slow", "-q", f"--junitxml={junit}"]
        if args.expression:
            command += ["-k", args.expression]
        started = time.perf_counter()
        status = subprocess.run(command, cwd=ROOT).returncode
        wall_s = time.perf_counter() - started
        results = read_results(junit) if junit.is_file() else []
    print(f"\nslow tests: {len(results)} run, wall {wall_s:.0f} s")
    for result in sorted(results, key=lambda r: -float(r["seconds"])):
        print(f"  {result['outcome']:<7} {float(result['seconds']):7.1f} s  {result['test']}")
    counts = {
        outcome: sum(r["outcome"] == outcome for r in results)
        for outcome in ("passed", "failed", "error", "skipped")
    }
    print("  " + ", ".join(f"{n} {outcome}" for outcome, n in counts.items() if n))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        record = {
            "command": " ".join(["benchmarks/slow_tests.py", *(argv if argv is not None else sys.argv[1:])]),
            "commit": _commit(),
            "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "wall_s": round(wall_s, 1),
            "counts": counts,
            "tests": results,
        }
        args.json.write_text(json.dumps(record, indent=2) + "\n")
    return status


if __name__ == "__main__":
    sys.exit(main())
