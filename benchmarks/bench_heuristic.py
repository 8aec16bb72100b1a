"""Heuristic baseline over many seeds: per-skill outcomes, the cell's success, seconds of sim.

Usage: .venv/bin/python benchmarks/bench_heuristic.py [--cells cell_configs/shelf_035.yaml ...]
       [--seeds 20] [--first-seed 0] [--skills sweep,push,transport] [--json PATH]

For each cell and seed it runs the skill sequence with heuristic parameters in the
simulator (one SimCell per cell, reset per seed) and prints, per cell: how often sweep
left every shelf object upright and inside, push left the grasp's overhang, transport stowed the item (inside,
upright, released), the cell's success rate, and the mean robot and wall seconds per
primitive. Progress is printed per seed.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

from executive.backends.sim.cell import SimCell
from executive.backends.sim.robot import SimRobot
from executive.config.loading import load_cell
from executive.skill_runner import CellSkills
from executive.success_check import check_success
from skills.execution import ExecutionState

CHECK_OF = {"sweep": "shelf_upright", "push": "graspable", "transport": "stowed"}


def run_cell(path: str, seeds: list[int], skills: list[str] | None) -> dict:
    cell = load_cell(path)
    config = cell.config
    sequence = skills or [step.skill for step in config.skills]
    sim = SimCell(cell, seeds[0])
    rows = []
    for index, seed in enumerate(seeds):
        if index:
            sim.reset(seed)
        robot = SimRobot(sim)
        runner = CellSkills(cell, robot, sim.state)
        steps = []
        for skill in sequence:
            outcome = runner.execute(skill, runner.heuristic(skill))
            steps.append(
                {
                    "skill": skill,
                    "state": outcome.state.value,
                    "reason": outcome.reason,
                    "ok": bool(outcome.checks.get(CHECK_OF[skill]))
                    and outcome.state is ExecutionState.SUCCEEDED,
                    "checks": outcome.checks,
                    "robot_time_s": round(outcome.robot_time_s, 2),
                    "wall_time_s": round(outcome.wall_time_s, 2),
                }
            )
            if outcome.state is not ExecutionState.SUCCEEDED:
                robot.clear_fault()
        verdict = check_success(
            sim.state(),
            max_tilt_deg=config.success.max_tilt_deg,
            in_shelf_margin_m=config.success.in_shelf_margin_m,
        )
        rows.append({"seed": seed, "success": verdict.success, "steps": steps})
        marks = " ".join(
            f"{s['skill']}={'ok' if s['ok'] else 'no'}" + (f" [{s['reason']}]" if s["reason"] else "")
            for s in steps
        )
        print(
            f"  {config.cell_id} seed {seed}: {'SUCCESS' if verdict.success else 'failed '} {marks}",
            flush=True,
        )
    sim.close()
    summary = {
        "cell": config.cell_id,
        "seeds": seeds,
        "success_rate": sum(r["success"] for r in rows) / len(rows),
        "per_skill": {},
    }
    for skill in sequence:
        entries = [s for r in rows for s in r["steps"] if s["skill"] == skill]
        summary["per_skill"][skill] = {
            "ok": sum(s["ok"] for s in entries),
            "runs": len(entries),
            "robot_time_s": round(statistics.mean(s["robot_time_s"] for s in entries), 2),
            "wall_time_s": round(statistics.mean(s["wall_time_s"] for s in entries), 2),
        }
    return {"summary": summary, "runs": rows}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cells", nargs="+", default=["cell_configs/shelf_035.yaml"])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--skills", help="comma-separated subset (default: each cell's sequence)")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    skills = args.skills.split(",") if args.skills else None
    results = []
    started = time.perf_counter()
    for path in args.cells:
        print(f"{path}: {len(seeds)} seeds", flush=True)
        results.append(run_cell(path, seeds, skills))
    print()
    print(
        "| cell | success | sweep reduced tilt | push graspable | transport stowed | s of sim per primitive (sweep / push / transport) |"
    )
    print("|---|---|---|---|---|---|")
    for result in results:
        summary = result["summary"]
        per = summary["per_skill"]
        cells = [
            f"{per[s]['ok']}/{per[s]['runs']}" if s in per else "-" for s in ("sweep", "push", "transport")
        ]
        times = " / ".join(
            f"{per[s]['robot_time_s']:.1f}" if s in per else "-" for s in ("sweep", "push", "transport")
        )
        print(f"| {summary['cell']} | {summary['success_rate']:.2f} | {' | '.join(cells)} | {times} |")
    print(f"\nwall time {time.perf_counter() - started:.0f} s")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
