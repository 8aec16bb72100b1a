"""Can a dynamics model rank sweep candidates? Real outcomes in the simulator vs model costs.

Usage:
  .venv/bin/python benchmarks/sweep_model_ranking.py sim --seeds 0-5 --candidates 40 --out out/sweep_ranking.json
  .venv/bin/python benchmarks/sweep_model_ranking.py score out/sweep_ranking.json models/checkpoints/sweep_ours.pt ...

``sim``: per seed of shelf_035, draws sweep candidates the way the planner draws them (the
cell's heuristic prior: candidate 0 is the heuristic itself), executes each from the same
physics snapshot and stores its real cost (the planner's cost on the real outcome) and
whether every shelf object ended upright and inside. ``score``: each checkpoint's predicted
cost of the stored candidates; prints per seed the predicted and real cost of the heuristic
and of the model's own best pick, the Spearman rank correlation, and how often that pick
really stood the objects up. This is the measurement behind ``planner.trust_margin``.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch
from scipy.stats import spearmanr

from executive.cell.open import open_cell
from executive.cell.planning import SkillPlanner, load_planner_parts
from executive.cell.skills import CellSkills
from executive.config.loading import load_cell
from models.dynamics.training import load_model
from models.planning.costs import candidate_costs, outcome_costs
from models.planning.optimisers import random_candidates

CELL = "cell_configs/shelf_035.yaml"


def _seeds(text: str) -> list[int]:
    first, _, last = text.partition("-")
    return list(range(int(first), int(last) + 1)) if last else [int(s) for s in text.split(",")]


def _problem(cell, demonstration, models, session):
    skills = CellSkills(cell, session.robot, session.ground_truth)
    planner = SkillPlanner(cell, skills, demonstration, models)
    return planner, planner.problem("sweep", session.ground_truth())


def simulate(seeds: list[int], count: int, out: str) -> None:
    cell = load_cell(CELL)
    demonstration, models, _ = load_planner_parts(cell)
    rows = []
    with open_cell(cell, seeds[0]) as session:
        for seed in seeds:
            session.reset(seed)
            start = session.snapshot()
            planner, parts = _problem(cell, demonstration, models, session)
            space = parts.problem.space
            candidates = random_candidates(
                count, len(space.names), torch.Generator().manual_seed(seed), planner.prior(parts), first=True
            )
            real, upright = [], []
            for candidate in candidates:
                session.restore(start)  # a new robot: read it below
                skills = CellSkills(cell, session.robot, session.ground_truth)
                parameters = {n: float(v) for n, v in zip(space.names, space.to_physical(candidate))}
                outcome = skills.execute("sweep", parameters)
                particles = planner.particles_of(session.ground_truth(), parts)
                real.append(float(outcome_costs(particles[None], parts.problem)[0]))
                upright.append(bool(outcome.checks["shelf_upright"]) and outcome.state.value == "succeeded")
            rows.append({"seed": seed, "candidates": candidates.tolist(), "real": real, "upright": upright})
            print(
                f"seed {seed}: {sum(upright)}/{count} candidates stood the objects up (heuristic: {upright[0]})"
            )
            with open(out, "w") as handle:
                json.dump(rows, handle)


def score(path: str, checkpoints: list[str]) -> None:
    cell = load_cell(CELL)
    demonstration, models, _ = load_planner_parts(cell)
    with open(path) as handle:
        rows = json.load(handle)
    with open_cell(cell, rows[0]["seed"]) as session:
        for checkpoint in checkpoints:
            chosen = dict(models, sweep=load_model(checkpoint))
            picks, correlations = 0, []
            print(f"\n{checkpoint}")
            for row in rows:
                session.reset(row["seed"])
                _, parts = _problem(cell, demonstration, chosen, session)
                with torch.no_grad():
                    candidates = torch.tensor(row["candidates"], dtype=torch.float64)
                    predicted = candidate_costs(chosen["sweep"], parts.problem, candidates).numpy()
                best = int(np.argmin(predicted))
                picks += row["upright"][best]
                correlations.append(spearmanr(predicted, row["real"]).correlation)
                print(
                    f"  seed {row['seed']}: heuristic predicted {predicted[0] * 1e6:.0f} mm^2, real "
                    f"{row['real'][0] * 1e6:.0f}; model's pick predicted {predicted[best] * 1e6:.0f}, real "
                    f"{row['real'][best] * 1e6:.0f}, upright {row['upright'][best]}"
                )
            print(
                f"  Spearman per seed {np.round(correlations, 2).tolist()}; the model's pick stood the objects "
                f"up on {picks}/{len(rows)} seeds, the heuristic on {sum(r['upright'][0] for r in rows)}"
            )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    run = commands.add_parser("sim")
    run.add_argument("--seeds", type=_seeds, default=_seeds("0-5"))
    run.add_argument("--candidates", type=int, default=40)
    run.add_argument("--out", required=True)
    rank = commands.add_parser("score")
    rank.add_argument("data")
    rank.add_argument("checkpoints", nargs="+")
    args = parser.parse_args()
    torch.set_num_threads(1)
    if args.command == "sim":
        simulate(args.seeds, args.candidates, args.out)
    else:
        score(args.data, args.checkpoints)


if __name__ == "__main__":
    main()
