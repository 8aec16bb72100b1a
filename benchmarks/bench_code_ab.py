"""A/B of two checkouts of this project on the planner's hot path, batch by batch.

For speed changes too small to see across separate benchmark runs on a shared machine
(whose speed drifts by a third from one minute to the next): one worker process per
checkout, each with the same skill's problem (shelf_035 seed 0, transport after the
heuristic push) and its own shipped model, scores the same batches in turn, alternating
A B, B A, ... on one core. Prints each checkout's median time and the median and
interquartile range of the per-pair ratios B / A, for a no-gradient batch of 100 candidates
(what random shooting and CEM score) and a 16-start gradient step (forward and backward:
a gradient of gradient descent's 16 starts on one worker), each on one thread; and with ``--kinds
plan-random_shooting,plan-cem,plan-gradient_descent`` whole plans of 1,000 candidates
around the cell's heuristic prior, each checkout on its own rollout pool of ``--workers``
processes (as the cells plan), one plan of A and one of B in turn.

Usage::

    python benchmarks/bench_code_ab.py CHECKOUT_A CHECKOUT_B [--skills sweep,push,transport]
        [--pairs 24] [--kinds nograd,grad,plan-random_shooting,plan-cem,plan-gradient_descent]
        [--workers 2] [--plans-before sweep,push] [--figure PATH]

A checkout is a directory holding this project (``git worktree add /tmp/base HEAD~3``). Each
worker imports the code of its checkout, which must have the same planning interface.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

BATCH, STARTS, WARM_UP = 100, 16, 3


def _worker(checkout: Path, skill: str, workers: int, before: list[str]) -> None:
    """Sets up ``skill``'s problem with ``checkout``'s code, then times one batch or plan per
    line of stdin (``nograd SEED``, ``grad SEED`` or ``plan-OPTIMISER SEED``), printing its
    seconds. ``before``: skills whose plans run on the same pool first (as a run plans sweep
    and push before transport)."""
    sys.path.insert(0, str(checkout))
    import torch

    from executive.cell.open import open_cell
    from executive.cell.planning import SkillPlanner
    from executive.cell.skills import CellSkills
    from executive.config.demonstrations import load_demonstration
    from executive.config.loading import load_cell
    from models.dynamics.training import load_planning_model
    from models.planning import costs, planner
    from models.planning.optimisers import Budget
    from models.planning.rollout_pool import RolloutPool

    if not Path(planner.__file__).resolve().is_relative_to(checkout.resolve()):
        raise SystemExit(f"{checkout}: imported {planner.__file__} instead")
    torch.set_num_threads(1)
    cell = load_cell(checkout / "cell_configs/shelf_035.yaml")
    demonstration = load_demonstration(cell.resolve(cell.config.demonstration))
    budget = Budget(samples=1000, iterations=5, time_limit_s=600)

    def setup(name: str):
        """``name``'s shipped planning model, problem and heuristic prior, from the scene a
        run plans it in (transport after the heuristic push)."""
        network = load_planning_model(checkout / f"models/checkpoints/{name}_ours.pt")
        with open_cell(cell, 0) as session:
            skills = CellSkills(cell, session.robot, session.ground_truth)
            if name == "transport":
                skills.execute("push", skills.heuristic("push"))
            skill_planner = SkillPlanner(cell, skills, demonstration, {name: network})
            parts = skill_planner.problem(name, session.ground_truth())
        return network, parts.problem, skill_planner.prior(parts, "heuristic")

    pool = RolloutPool(workers) if workers else None

    def plan(network, problem, prior, optimiser: str, seed: int) -> None:
        planner.plan(network, problem, optimiser=optimiser, budget=budget, seed=seed, prior=prior, pool=pool)

    for name in before:
        for optimiser in ("random_shooting", "cem", "gradient_descent"):
            plan(*setup(name), optimiser, 0)
    model, problem, prior = setup(skill)
    dimension = len(problem.space.names)
    cache: dict = {}

    def candidates(count: int, seed: int):
        generator = torch.Generator().manual_seed(seed)
        return torch.rand(count, dimension, generator=generator, dtype=torch.float64) * 2 - 1

    def nograd(seed: int) -> None:
        with torch.no_grad():
            costs.candidate_costs(model, problem, candidates(BATCH, seed), cache)

    def grad(seed: int) -> None:
        starts = candidates(STARTS, seed).requires_grad_(True)
        costs.candidate_costs(model, problem, starts, cache).sum().backward()

    for seed in range(WARM_UP):
        nograd(seed)
        grad(seed)
    if pool is not None:
        pool.wait_ready()
        plan(model, problem, prior, "random_shooting", 0)
    print("ready", flush=True)
    for line in sys.stdin:
        kind, seed = line.split()
        started = time.perf_counter()
        if kind.startswith("plan-"):
            plan(model, problem, prior, kind.removeprefix("plan-"), int(seed))
        else:
            (nograd if kind == "nograd" else grad)(int(seed))
        print(f"{time.perf_counter() - started:.6f}", flush=True)
    if pool is not None:
        pool.close()


def _start(checkout: Path, skill: str, workers: int, before: str) -> subprocess.Popen:
    process = subprocess.Popen(
        [sys.executable, __file__, "--worker", str(checkout), skill, str(workers), before],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    if process.stdout.readline().strip() != "ready":
        raise SystemExit(f"{checkout}: the worker did not start (run it with --worker to see why)")
    return process


def _time(process: subprocess.Popen, kind: str, seed: int) -> float:
    process.stdin.write(f"{kind} {seed}\n")
    process.stdin.flush()
    return float(process.stdout.readline())


def _revision(checkout: Path) -> str:
    """The checkout's git commit (short), with ``+`` if its tracked files differ from it."""

    def git(*command: str) -> str:
        result = subprocess.run(["git", "-C", str(checkout), *command], capture_output=True, text=True)
        return result.stdout.strip() if result.returncode == 0 else ""

    commit = git("rev-parse", "--short", "HEAD") or "unknown"
    return commit + ("+" if git("status", "--porcelain", "--untracked-files=no") else "")


def ratio_figure(rows: list[tuple[str, float, float, float]], path: Path, title: str):
    """A PNG (matplotlib, Agg): per (label, median, first quartile, third quartile) row, the
    median ratio B / A as a dot on its interquartile range, against the line at 1 (left of
    it B is faster). Returns the matplotlib ``Figure``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(8.0, 1.6 + 0.3 * len(rows)), layout="constrained")
    FigureCanvasAgg(figure)
    axes = figure.add_subplot()
    positions = list(range(len(rows)))[::-1]  # the first row on top
    medians = [median for _, median, _, _ in rows]
    below = [median - first for _, median, first, _ in rows]
    above = [third - median for _, median, _, third in rows]
    axes.errorbar(
        medians,
        positions,
        xerr=[below, above],
        fmt="o",
        color="tab:blue",
        ecolor="tab:blue",
        elinewidth=3,
        label="median ratio, interquartile range",
    )
    for position, median in zip(positions, medians):
        axes.annotate(
            f"{median:.2f}", (median, position), xytext=(6, 4), textcoords="offset points", fontsize=8
        )
    axes.axvline(1.0, color="tab:red", linewidth=1.5, label="equal time (B / A = 1)")
    axes.set_yticks(positions, [label for label, _, _, _ in rows])
    axes.set_xlabel("time B / A (below 1: B faster)")
    axes.set_title(title, fontsize=10)
    axes.grid(axis="x", color="0.9")
    axes.legend(loc="lower right", fontsize=8)
    figure.savefig(path, dpi=110)
    return figure


def main() -> int:
    if len(sys.argv) == 6 and sys.argv[1] == "--worker":
        _worker(
            Path(sys.argv[2]),
            sys.argv[3],
            int(sys.argv[4]),
            [name for name in sys.argv[5].split(",") if name],
        )
        return 0
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("a", type=Path, help="checkout A (the baseline)")
    parser.add_argument("b", type=Path, help="checkout B")
    parser.add_argument("--skills", default="sweep,push,transport")
    parser.add_argument("--pairs", type=int, default=24, help="A/B pairs per skill and kind")
    parser.add_argument(
        "--kinds",
        default="nograd,grad",
        help="nograd (100 candidates), grad (16 starts), plan-random_shooting, plan-cem, plan-gradient_descent",
    )
    parser.add_argument("--workers", type=int, default=2, help="rollout workers of each checkout's plans")
    parser.add_argument(
        "--figure", type=Path, help="a PNG of the median ratios and their interquartile ranges"
    )
    parser.add_argument(
        "--plans-before",
        default="",
        help="skills planned first on the same pool (3 plans each, untimed), e.g. sweep,push before transport",
    )
    args = parser.parse_args()
    kinds = args.kinds.split(",")
    pool_size = args.workers if any(kind.startswith("plan-") for kind in kinds) else 0
    summary: list[tuple[str, float, float, float]] = []
    for skill in args.skills.split(","):
        workers = tuple(
            _start(checkout, skill, pool_size, args.plans_before) for checkout in (args.a, args.b)
        )
        for kind in kinds:
            times: tuple[list[float], list[float]] = ([], [])
            for pair in range(args.pairs):
                seed = 100 + pair
                order = (0, 1) if pair % 2 == 0 else (1, 0)
                for index in order:
                    times[index].append(_time(workers[index], kind, seed))
            ratios = sorted(b / a for a, b in zip(*times))
            quartiles = ratios[len(ratios) // 4], ratios[3 * len(ratios) // 4]
            summary.append((f"{skill} {kind}", statistics.median(ratios), *quartiles))
            print(
                f"{skill} {kind}: A {statistics.median(times[0]):.3f} s, "
                f"B {statistics.median(times[1]):.3f} s, B / A median {statistics.median(ratios):.3f} "
                f"[IQR {quartiles[0]:.3f}, {quartiles[1]:.3f}] over {args.pairs} pairs",
                flush=True,
            )
        for worker in workers:
            worker.stdin.close()
            worker.wait()
    if args.figure:
        a, b = (f"{_revision(checkout)} ({checkout})" for checkout in (args.a, args.b))
        title = f"B = {b}, A = {a}: median and interquartile range of {args.pairs} alternated pairs"
        ratio_figure(summary, args.figure, title)
        print(f"figure written to {args.figure}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
