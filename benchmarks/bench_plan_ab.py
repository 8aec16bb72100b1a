"""A/B of planning speed between checkpoints of one skill, in one process.

Alternates plans of 1,000 candidates (CEM by default: 5 x 200; no prior unless ``--prior
heuristic``) between the checkpoints, each loaded as the executive plans
(:func:`models.dynamics.training.load_planning_model`), on shelf_035 seed 0 (transport after the
heuristic push); prints each plan's time and cost (the plan's, and the search's best before
the prior's trust margin), each variant's median and its speed against the first.
Alternating in one process keeps the ratios meaningful on a shared, noisy machine, where the
same plan's absolute time varies by a third between runs.

``--reference`` also runs each checkpoint on the reference message passing (every edge of
the last round, one operator per step: :func:`bench_planning.reference_path`), so one run
gives the speed-up of the fused path. ``--optimiser`` picks another optimiser; ``--starts
16,32`` runs each variant with each number of gradient-descent starts (``Budget.starts``),
``--descent-shares 0.5,0.2`` with each share of the samples spent on its steps
(``Budget.descent_share``), ``--step-rules adam,line_search`` with each of its step rules
(``Budget.step_rule``), ``--line-search-trials 5,2`` with each number of line-search points
per gradient (``Budget.line_search_trials``); each plan also prints its search's best
cost, and the summary each variant's geometric mean of that cost against the first
variant's, plan by plan. Repeat r plans with seed r (``--first-seed N``: seed N + r, fresh
plans for a second look): fresh candidates, so fresh graph shapes, as in a run.

Usage::

    python benchmarks/bench_plan_ab.py SKILL CHECKPOINT [CHECKPOINT ...] [--repeats 5] [--first-seed 0] [--threads 2]
        [--reference] [--optimiser cem|random_shooting|gradient_descent] [--workers 2 [--pool-only]]
        [--starts 16,32] [--descent-shares 0.5,0.2] [--step-rules adam,line_search]
        [--line-search-trials 5,2] [--prior none|heuristic]
"""

from __future__ import annotations

import argparse
import itertools
import statistics
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench_planning import reference_path  # noqa: E402

from executive.cell.open import open_cell  # noqa: E402
from executive.cell.planning import SkillPlanner  # noqa: E402
from executive.cell.skills import CellSkills  # noqa: E402
from executive.config.demonstrations import load_demonstration  # noqa: E402
from executive.config.loading import load_cell  # noqa: E402
from models.dynamics.training import load_planning_model  # noqa: E402
from models.planning.optimisers import OPTIMISERS, Budget  # noqa: E402
from models.planning.planner import plan  # noqa: E402
from models.planning.rollout_pool import RolloutPool  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("skill", choices=["sweep", "push", "transport"])
    parser.add_argument("checkpoints", nargs="+", type=Path)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--first-seed", type=int, default=0, help="repeat r plans with seed first-seed + r")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--cell", default="cell_configs/shelf_035.yaml")
    parser.add_argument("--reference", action="store_true", help="also each checkpoint on the reference path")
    parser.add_argument("--optimiser", default="cem", choices=OPTIMISERS)
    parser.add_argument(
        "--workers", type=int, default=0, help="also each checkpoint on a rollout pool of this many processes"
    )
    parser.add_argument("--pool-only", action="store_true", help="with --workers: only the pool variants")
    parser.add_argument(
        "--prior",
        default="none",
        choices=["none", "heuristic"],
        help="plan around the cell's heuristic prior",
    )
    parser.add_argument(
        "--starts",
        default="",
        help="comma-separated gradient-descent starts, each a variant (default: Budget's)",
    )
    parser.add_argument(
        "--descent-shares",
        default="",
        help="comma-separated gradient-descent shares of the samples, each a variant (default: Budget's)",
    )
    parser.add_argument(
        "--step-rules",
        default="",
        help="comma-separated gradient-descent step rules, each a variant (default: Budget's)",
    )
    parser.add_argument(
        "--line-search-trials",
        default="",
        help="comma-separated line-search points per gradient, each a variant (default: Budget's)",
    )
    args = parser.parse_args()
    starts = [int(value) for value in args.starts.split(",") if value] or [Budget().starts]
    rules = [value for value in args.step_rules.split(",") if value] or [Budget().step_rule]
    trials = [int(value) for value in args.line_search_trials.split(",") if value] or [
        Budget().line_search_trials
    ]
    shares = [float(value) for value in args.descent_shares.split(",") if value] or [Budget().descent_share]
    pool = RolloutPool(args.workers) if args.workers else None
    torch.set_num_threads(args.threads)
    cell = load_cell(args.cell)
    demonstration = load_demonstration(cell.resolve(cell.config.demonstration))
    with open_cell(cell, 0) as session:
        skills = CellSkills(cell, session.robot, session.ground_truth)
        if args.skill == "transport":
            skills.execute("push", skills.heuristic("push"))
        scene = session.ground_truth()
        names = [path.name for path in args.checkpoints]
        models = [load_planning_model(path) for path in args.checkpoints]
        if args.reference:
            names = [f"{name} ({path})" for name in names for path in ("shipped", "reference")]
            models = [
                network
                for path in args.checkpoints
                for network in (load_planning_model(path), reference_path(load_planning_model(path)))
            ]
        planners = [SkillPlanner(cell, skills, demonstration, {args.skill: model}) for model in models]
        parts = [planner.problem(args.skill, scene) for planner in planners]
        problems = [part.problem for part in parts]
        # The cell's prior (the heuristic, its share of the samples, its trust margin) or none.
        priors = [planner.prior(part, args.prior) for planner, part in zip(planners, parts)]
    # One variant per (step rule, line-search points, descent share, starts, in-process or
    # pool, checkpoint), in that nesting.
    placements = [None] if pool is None else ([pool] if args.pool_only else [None, pool])
    variants = []
    for rule, points, share, count, where in itertools.product(rules, trials, shares, starts, placements):
        for name, model, problem, prior in zip(names, models, problems, priors):
            label = name + (f" ({args.workers} workers)" if where is not None else "")
            label += f" ({rule})" if len(rules) > 1 else ""
            label += f" ({points} line-search points)" if len(trials) > 1 else ""
            label += f" ({count} starts)" if len(starts) > 1 else ""
            label += f" (descent share {share:g})" if len(shares) > 1 else ""
            budget = Budget(
                samples=1000,
                iterations=5,
                time_limit_s=600,
                starts=count,
                descent_share=share,
                step_rule=rule,
                line_search_trials=points,
            )
            variants.append((label, model, problem, prior, where, budget))
    if pool is not None:
        pool.wait_ready()
    times: list[list[float]] = [[] for _ in variants]
    best_costs: list[list[float]] = [[] for _ in variants]
    for repeat in range(args.repeats):
        for index, (label, model, problem, prior, where, budget) in enumerate(variants):
            started = time.perf_counter()
            result = plan(
                model,
                problem,
                optimiser=args.optimiser,
                budget=budget,
                seed=args.first_seed + repeat,
                prior=prior,
                pool=where,
            )
            times[index].append(time.perf_counter() - started)
            best_costs[index].append(result.history[-1])
            print(
                f"repeat {repeat + 1}/{args.repeats} {label}: {times[index][-1]:.2f} s, "
                f"cost {result.cost:.4g} (search's best {result.history[-1]:.4g})",
                flush=True,
            )
    base = statistics.median(times[0])
    for (name, *_), runs, found in zip(variants, times, best_costs):
        median = statistics.median(runs)
        ratios = [cost / first for cost, first in zip(found, best_costs[0])]
        print(f"{name}: median {median:.2f} s per {args.optimiser} plan of 1000 ({', '.join(f'{t:.2f}' for t in runs)}), "
              f"{base / median:.2f}x the first; search's best cost {statistics.geometric_mean(ratios):.4f}x "
              f"the first's (geometric mean; per plan {min(ratios):.4f}-{max(ratios):.4f})")  # fmt: skip
    if pool is not None:
        pool.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
