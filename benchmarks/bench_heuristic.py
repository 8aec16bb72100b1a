"""Heuristic baseline over many seeds: per-skill outcomes, the cell's success, seconds of sim.

Usage: .venv/bin/python benchmarks/bench_heuristic.py [--cells cell_configs/shelf_035.yaml ...]
       [--seeds 20] [--first-seed 0] [--skills sweep,push,transport] [--json PATH]

For each cell and seed it runs the skill chain with heuristic parameters through the chain
runner (:func:`executive.cell.run.run_tree_trials`: one opened cell per cell, reset per
seed, the compiled behavior tree ticked to its end) with ``recovery="none"``: one attempt
per skill, no retries and no fallbacks, each skill's verification recorded without
stopping the chain, which ends at the first skill whose execution fails (the later steps
are not run). ``--skills`` runs a copy of the cell whose chain is that subset, in that
order. It prints, per cell: how often sweep left every shelf object upright and inside,
push left the grasp's overhang, transport stowed the item (inside, upright, released), out
of the seeds (a step the chain did not reach counts as not done), the cell's success rate,
and the mean robot seconds per primitive over the steps that ran (the JSON also keeps their
wall seconds). Progress is printed per seed.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import sys
import time
from pathlib import Path

from executive.cell.run import RunOptions, run_tree_trials
from executive.config.loading import load_cell

CHECK_OF = {"sweep": "shelf_upright", "push": "graspable", "transport": "stowed"}
RECOVERY = "none"  # one heuristic attempt per skill: the baseline, not the cell's recovery


class _TimedExecution:
    """A skill execution that records its wall seconds from start to its last tick."""

    def __init__(self, execution, skill: str, wall_s: dict[str, float]):
        self._execution, self._skill, self._wall_s = execution, skill, wall_s

    def __getattr__(self, name):
        return getattr(self._execution, name)

    def start(self) -> None:
        self._started = time.perf_counter()
        self._wall_s[self._skill] = 0.0
        self._execution.start()

    def tick(self):
        try:
            return self._execution.tick()
        finally:
            self._wall_s[self._skill] = time.perf_counter() - self._started


class _TimedServices:
    """The tree's services, timing each execution (the run report keeps robot time only)."""

    def __init__(self, services, wall_s: dict[str, float]):
        self._services, self._wall_s = services, wall_s

    def __getattr__(self, name):
        return getattr(self._services, name)

    def execution(self, request, parameters):
        return _TimedExecution(self._services.execution(request, parameters), request.skill, self._wall_s)


def _chain_cell(cell, skills: list[str] | None):
    """``cell`` itself, or a copy whose skill chain is ``skills`` in that order."""
    if not skills:
        return cell
    steps = {step.skill: step for step in cell.config.skills}
    unknown = [skill for skill in skills if skill not in steps]
    if unknown:
        raise KeyError(f"skills {unknown} are not steps of cell {cell.config.cell_id!r}")
    return dataclasses.replace(
        cell, config=cell.config.model_copy(update={"skills": [steps[skill] for skill in skills]})
    )


def _step_row(step: dict, wall_s: dict[str, float]) -> dict:
    ran = step["status"] != "not_run"
    robot_time_s = step.get("robot_time_s") if ran else None
    return {
        "skill": step["skill"],
        "status": step["status"],
        "reason": step.get("reason") if ran else "not run",
        "ok": bool(step.get("checks", {}).get(CHECK_OF[step["skill"]])) and step["status"] == "succeeded",
        "params": step["params"],
        "checks": step.get("checks", {}),
        "robot_time_s": None if robot_time_s is None else round(robot_time_s, 2),
        "wall_time_s": round(wall_s[step["skill"]], 2) if step["skill"] in wall_s else None,
    }


def _mean(values: list[float]) -> float | None:
    return round(statistics.mean(values), 2) if values else None


def run_cell(path: str, seeds: list[int], skills: list[str] | None) -> dict:
    cell = _chain_cell(load_cell(path), skills)
    config = cell.config
    sequence = [step.skill for step in config.skills]
    walls: list[dict[str, float]] = []  # per run, skill -> wall seconds of its execution
    rows = []

    def wrap(services):
        walls.append({})
        return _TimedServices(services, walls[-1])

    def on_report(report: dict) -> None:
        steps = [_step_row(step, walls[-1]) for step in report["steps"]]
        rows.append({"seed": report["seed"], "success": report["success"], "steps": steps})
        marks = " ".join(
            f"{s['skill']}={'ok' if s['ok'] else 'no'}" + (f" [{s['reason']}]" if s["reason"] else "")
            for s in steps
        )
        print(
            f"  {config.cell_id} seed {report['seed']}: {'SUCCESS' if report['success'] else 'failed '} {marks}",
            flush=True,
        )

    run_tree_trials(
        cell, seeds, RunOptions(heuristic=True, recovery=RECOVERY, wrap_services=wrap, on_report=on_report)
    )
    summary = {
        "cell": config.cell_id,
        "seeds": seeds,
        "recovery": RECOVERY,
        "success_rate": sum(r["success"] for r in rows) / len(rows),
        "per_skill": {},
    }
    for skill in sequence:
        entries = [s for r in rows for s in r["steps"] if s["skill"] == skill]
        ran = [s for s in entries if s["status"] != "not_run"]
        summary["per_skill"][skill] = {
            "ok": sum(s["ok"] for s in entries),
            "runs": len(entries),
            "ran": len(ran),
            "robot_time_s": _mean([s["robot_time_s"] for s in ran if s["robot_time_s"] is not None]),
            "wall_time_s": _mean([s["wall_time_s"] for s in ran if s["wall_time_s"] is not None]),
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
            f"{per[s]['robot_time_s']:.1f}" if s in per and per[s]["robot_time_s"] is not None else "-"
            for s in ("sweep", "push", "transport")
        )
        print(f"| {summary['cell']} | {summary['success_rate']:.2f} | {' | '.join(cells)} | {times} |")
    print(f"\nwall time {time.perf_counter() - started:.0f} s")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
