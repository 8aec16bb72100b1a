"""Seconds per 1,000-candidate plan with and without an ensemble, alternated on fresh seeds.

Usage:
  .venv/bin/python benchmarks/bench_ensemble_planning.py --skill sweep \\
      --members models/checkpoints/sweep_ours_e1.pt models/checkpoints/sweep_ours_e2.pt \\
      [--cell cell_configs/shelf_035.yaml] [--cost success] [--seeds 100-104] [--workers 2] [--json PATH]

Per seed of the cell, the skill's problem is built from the settled scene (transport after a
heuristic push, as in a run) and planned twice, alternating which goes first: with the cell's
model alone and with the model plus the ``--members`` (:class:`models.planning.planner.Ensemble`,
the cell's ``model.ensemble_top_k`` and spread weight), both with the cell's optimiser, budget
and heuristic prior and ``--cost``, on one rollout pool of ``--workers`` processes (the
members score in the planning process, as in a run). Prints each plan's seconds and the median
of each, and their ratio: compare ratios, not absolute times (the machine is shared).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _seeds(text: str) -> list[int]:
    first, _, last = text.partition("-")
    return list(range(int(first), int(last) + 1)) if last else [int(s) for s in text.split(",")]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cell", default="cell_configs/shelf_035.yaml")
    parser.add_argument("--skill", required=True, choices=["sweep", "push", "transport"])
    parser.add_argument("--members", nargs="+", required=True, help="the further models' checkpoints")
    parser.add_argument("--cost", choices=["keyframe", "success"], default="success")
    parser.add_argument("--seeds", type=_seeds, default=_seeds("100-104"))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    for path in args.members:
        if not Path(path).is_file():
            print(f"error: --members: {path}: no such checkpoint", file=sys.stderr)
            return 2

    import torch

    from executive.cell.open import open_cell
    from executive.cell.planning import SkillPlanner, load_planner_parts, start_pool
    from executive.cell.skills import CellSkills
    from executive.config.loading import load_cell
    from models.dynamics.training import load_planning_model

    torch.set_num_threads(1)
    cell = load_cell(args.cell)
    planner_config = cell.config.planner.model_copy(update={"cost": args.cost})
    cell = dataclasses.replace(cell, config=cell.config.model_copy(update={"planner": planner_config}))
    demonstration, models, _ = load_planner_parts(cell)
    members = [load_planning_model(path) for path in args.members]
    pool = start_pool(cell, args.workers)
    rows = []
    try:
        with open_cell(cell, args.seeds[0]) as session:
            for number, seed in enumerate(args.seeds):
                order = ("alone", "ensemble") if number % 2 == 0 else ("ensemble", "alone")
                for variant in order:
                    session.reset(seed)
                    skills = CellSkills(cell, session.robot, session.ground_truth)
                    if args.skill == "transport":
                        skills.execute("push", skills.heuristic("push"))
                    ensembles = {args.skill: members} if variant == "ensemble" else None
                    planner = SkillPlanner(
                        cell, skills, demonstration, models, pool=pool, ensembles=ensembles
                    )
                    result, _ = planner.plan(args.skill, session.ground_truth(), seed=seed)
                    rows.append(
                        {
                            "seed": seed,
                            "variant": variant,
                            "plan_time_s": result.plan_time_s,
                            "evaluated": result.evaluated,
                            "ensemble_size": result.ensemble_size,
                            "decision": result.decision,
                        }
                    )
                    print(
                        f"seed {seed} {variant}: {result.plan_time_s:.2f} s, {result.evaluated} candidates, "
                        f"{result.ensemble_size} model(s), {result.decision}",
                        flush=True,
                    )
    finally:
        if pool is not None:
            pool.close()
    medians = {
        variant: statistics.median(r["plan_time_s"] for r in rows if r["variant"] == variant)
        for variant in ("alone", "ensemble")
    }
    print(
        f"{args.skill}: median {medians['alone']:.2f} s alone, {medians['ensemble']:.2f} s with "
        f"{len(members)} more model(s): x{medians['ensemble'] / medians['alone']:.2f}"
    )
    if args.json:
        args.json.write_text(json.dumps({"rows": rows, "medians_s": medians}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
