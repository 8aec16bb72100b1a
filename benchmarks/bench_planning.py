"""The planning benchmark: candidates/s, seconds per plan per optimiser, GNN vs simulator cost.

All figures come from one run on one machine, so their ratios are meaningful even when the
machine is shared and noisy:

- ``baseline``: the plain path, one candidate at a time through
  :func:`models.dynamics.evaluation.rollout`-style per-candidate Python collation, padded, float32.
- ``batched``: :func:`models.planning.batched_rollout.rollout_candidates` (tensor-only, no padding,
  blocked edges, split first layer, one shared static node), float32, then bfloat16 (weights
  held in bfloat16, :func:`models.dynamics.training.load_planning_model`, as the executive plans), then
  bfloat16 with the key poses all candidates share rolled once (``share_prefix``,
  transport's first 7 of 14): all on the reference message passing; then today's path (the
  fused message passing, no object-to-gripper edges in the last round), then that
  ``torch.compile``d (``--compile``; the one-time compile is timed apart).
- seconds per plan of 1,000 candidates (``--candidates``) for each optimiser, the best and the
  median of ``--plan-repeats`` plans (seeds 0, 1, ...: fresh candidates each): eager on the ``reference`` path (every edge of the last
  round, no fused kernels), eager on today's path (the
  fused no-gradient message passing of :mod:`models.dynamics.message_passing`, the last round's
  object-to-gripper edges skipped), today's path on a rollout pool of ``--workers`` processes
  (:mod:`models.planning.rollout_pool`, one core each; 0 skips it), and (with ``--compile``) compiled, after one untimed
  warm-up plan (the first compiled plan recompiles for its batch shapes). NB: gradient descent's
  gradients (its line search's, one per start, or with ``step_rule="adam"`` its Adam steps)
  run the reference message passing on every path (edge rows padded, as the fused path pads
  them), the line search's points the path's own; on the pool path they run in the
  workers, its starts split between them. NB: every path's plans keep a shared prefix's outcome
  across their batches (:func:`models.planning.batched_rollout.rollout_candidates`' ``prefix_cache``;
  transport only).
- ``--prior heuristic``: every plan searches around the cell's heuristic prior, as the cells'
  planner does (half the samples near it, where transport's item sits among the shelf
  objects: more contact, more edges, slower plans); ``none`` (the default) samples the
  bounds only.
- ``--kinds``: several checkpoint kinds in the same run (e.g. ``ours,ours_full``: the shipped
  reduced model against the full one).
- the simulator's cost per candidate: executing one candidate's skill in the simulated cell
  (wall time), against the model's wall time per candidate.

Usage::

    python benchmarks/bench_planning.py [--skills sweep,push,transport] [--kinds ours,ours_full]
        [--checkpoint-dir DIR] [--candidates 1000] [--plan-repeats 3] [--threads 2] [--workers 2]
        [--compile] [--prior none|heuristic] [--json PATH] [--figure PATH]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from executive.cell.open import open_cell  # noqa: E402
from executive.cell.planning import CHECKPOINT_DIR, SkillPlanner  # noqa: E402
from executive.cell.skills import CellSkills  # noqa: E402
from executive.config.demonstrations import load_demonstration  # noqa: E402
from executive.config.loading import load_cell  # noqa: E402
from models.dynamics.training import MAX_FIXTURES, MAX_OBJECTS, load_model, load_planning_model  # noqa: E402
from models.dynamics.transitions import collate  # noqa: E402
from models.planning.batched_rollout import gripper_layouts_for, rollout_candidates  # noqa: E402
from models.planning.optimisers import OPTIMISERS, Budget  # noqa: E402
from models.planning.planner import plan  # noqa: E402
from models.planning.rollout_pool import RolloutPool  # noqa: E402
from skills.geometry.batched_rotations import rotate_vector  # noqa: E402


def baseline_candidates_per_s(model, problem, count: int) -> float:
    """One candidate at a time, padded numpy collation per key pose (the old rollout path)."""
    generator = torch.Generator().manual_seed(0)
    physical = problem.space.to_physical(
        torch.rand(count, len(problem.space.names), generator=generator) * 2 - 1
    )
    poses = problem.primitive.key_poses(problem.context, physical.double())
    layouts = gripper_layouts_for(model, tuple(spec.label for spec in problem.primitive.specs))
    scene = problem.scene
    started = time.perf_counter()
    with torch.no_grad():
        for candidate in range(count):
            current = scene.object_particles.numpy()
            position, quaternion = scene.gripper_position_m, scene.gripper_quaternion_wxyz
            for pose in range(poses.positions_in_world_m.shape[1]):
                target_p = poses.positions_in_world_m[candidate, pose].float()
                target_q = poses.quaternions_wxyz_in_world[candidate, pose].float()
                now = (position + rotate_vector(quaternion, layouts[pose])).numpy()
                planned = (target_p + rotate_vector(target_q, layouts[pose])).numpy()
                step = {
                    "object_particles": current,
                    "object_next": current,
                    "object_offsets": current - current.mean(axis=1, keepdims=True),
                    "object_is_item": scene.object_is_item.numpy(),
                    "fixture_particles": scene.fixture_particles.numpy(),
                    "gripper_particles": now,
                    "gripper_motion": planned - now,
                    "gripper_next": planned,
                }
                objects, _ = model(collate([step], MAX_OBJECTS, MAX_FIXTURES))
                current = objects[0, : len(scene.names)].numpy()
                position, quaternion = target_p, target_q
    return count / (time.perf_counter() - started)


def batched_candidates_per_s(
    model, problem, count: int, *, bfloat16: bool, share_prefix: bool = True, repeats: int = 2
) -> float:
    """Candidates/s of the batched rollout (best of ``repeats``)."""
    generator = torch.Generator().manual_seed(0)
    physical = problem.space.to_physical(
        torch.rand(count, len(problem.space.names), generator=generator) * 2 - 1
    )
    poses = problem.primitive.key_poses(problem.context, physical.double())
    layouts = gripper_layouts_for(model, tuple(spec.label for spec in problem.primitive.specs))
    best = float("inf")
    with torch.no_grad():
        for _ in range(repeats):
            started = time.perf_counter()
            rollout_candidates(
                model,
                problem.scene,
                poses.positions_in_world_m,
                poses.quaternions_wxyz_in_world,
                layouts,
                bfloat16=bfloat16,
                share_prefix=share_prefix,
            )
            best = min(best, time.perf_counter() - started)
    return count / best


def plan_seconds(model, problem, candidates: int, repeats: int, pool=None, prior=None) -> dict:
    """Per optimiser: the best and median seconds of ``repeats`` plans, candidates evaluated
    and the first plan's cost. Seeds 0, 1, ...: each plan draws new candidates, so new graph
    shapes, as plans in a run do (a repeated seed would find every kernel already built).
    ``pool``: score on that :class:`models.planning.rollout_pool.RolloutPool`; ``prior``: search
    around it (:class:`models.planning.optimisers.Prior`), as the cells' planner does."""
    row = {}
    for optimiser in OPTIMISERS:
        budget = Budget(samples=candidates, iterations=5, time_limit_s=600)
        results = [
            plan(model, problem, optimiser=optimiser, budget=budget, seed=seed, pool=pool, prior=prior)
            for seed in range(repeats)
        ]
        seconds = [result.plan_time_s for result in results]
        row[f"{optimiser}_s_per_plan"] = min(seconds)
        row[f"{optimiser}_s_per_plan_median"] = float(np.median(seconds))
        row[f"{optimiser}_candidates"] = results[0].evaluated
        row[f"{optimiser}_cost"] = results[0].cost
    return row


def plan_time_figure(rows: list[dict], paths: list[str], path: Path, target_s: float = 2.0):
    """A PNG bar chart (matplotlib, Agg): median seconds per plan, one group per skill and
    optimiser, one bar per code path, with the ``target_s`` line. Returns the ``Figure``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    colours = {"reference": "0.65", "eager": "tab:blue", "pool": "tab:green", "compiled": "tab:orange"}
    short = {"random_shooting": "RS", "cem": "CEM", "gradient_descent": "GD"}
    groups = [(row, optimiser) for row in rows for optimiser in short]
    bar_height = 0.8 / len(paths)
    figure = Figure(figsize=(8.0, 1.4 + 0.22 * len(groups) * len(paths)), layout="constrained")
    FigureCanvasAgg(figure)
    axes = figure.add_subplot()
    for offset, name in enumerate(paths):
        # Groups top to bottom, the paths in order within each group.
        centres = [
            len(groups) - 1 - index + 0.4 - (offset + 0.5) * bar_height for index in range(len(groups))
        ]
        seconds = [row[f"{name}_{optimiser}_s_per_plan_median"] for row, optimiser in groups]
        bars = axes.barh(
            centres, seconds, height=bar_height * 0.9, color=colours.get(name, "black"), label=name
        )
        axes.bar_label(bars, labels=[f"{value:.2f}" for value in seconds], padding=3, fontsize=7)
    axes.axvline(target_s, color="tab:red", linewidth=1.5, label=f"{target_s:g} s target")
    axes.set_yticks(
        range(len(groups))[::-1],
        [f"{row['kind']} {row['skill']}, {short[optimiser]}" for row, optimiser in groups],
    )
    axes.set_xlabel("median seconds per plan (s)")
    axes.set_title("seconds per plan of 1,000 candidates (one run, fresh seeds)", fontsize=10)
    axes.margins(x=0.12)
    axes.legend(loc="lower right", fontsize=8)
    figure.savefig(path, dpi=110)
    return figure


def reference_path(model: torch.nn.Module) -> torch.nn.Module:
    """``model`` run the way it was before the fused path: every edge in the last round, the
    reference message passing, and every candidate rolled through every key pose after the
    shared prefix (no sharing of untouched candidates; same weights; the object outputs
    agree to bf16 rounding)."""
    model.gripper_reach_m = None
    propagate, forward = model.propagate, model.forward
    model.propagate = lambda *args, **kwargs: propagate(*args, **{**kwargs, "fused": False})
    model.forward = lambda batch, **kwargs: forward(batch)  # predict_gripper defaults to True
    return model


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cell", default="cell_configs/shelf_035.yaml")
    parser.add_argument("--skills", default="sweep,push,transport")
    parser.add_argument("--checkpoint-dir", type=Path, default=CHECKPOINT_DIR)
    parser.add_argument("--kinds", default="ours", help="checkpoint kinds, {skill}_{kind}.pt")
    parser.add_argument("--candidates", type=int, default=1000)
    parser.add_argument("--baseline-candidates", type=int, default=10)
    parser.add_argument("--plan-repeats", type=int, default=3, help="plans per optimiser (best and median)")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--compile", action="store_true", help="also measure torch.compile'd message passing")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--workers", type=int, default=2, help="also plan on a rollout pool of this many processes (0: not)"
    )
    parser.add_argument("--json", type=Path)
    parser.add_argument("--figure", type=Path, help="a PNG of the median seconds per plan on each path")
    parser.add_argument(
        "--prior",
        choices=["none", "heuristic"],
        default="none",
        help="plan around the cell's heuristic prior, as the cells do (their candidates meet more contact: slower)",
    )
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    pool = RolloutPool(args.workers) if args.workers else None  # forked now, before the simulator

    cell = load_cell(args.cell)
    demonstration = load_demonstration(cell.resolve(cell.config.demonstration))
    session = open_cell(cell, args.seed)

    def reset_skills() -> CellSkills:
        """Resets the scene to ``args.seed``; the skills on the session's new robot."""
        session.reset(args.seed)
        return CellSkills(cell, session.robot, session.ground_truth)

    rows = []
    sim_seconds: dict[str, float] = {}
    for kind in args.kinds.split(","):
        for skill in args.skills.split(","):
            checkpoint = args.checkpoint_dir / f"{skill}_{kind}.pt"
            # float32 weights: the baseline and the fp32 column, both on the reference path
            model = reference_path(load_model(checkpoint))
            planning = load_planning_model(checkpoint)  # bfloat16 weights, as the executive plans
            reference = reference_path(load_planning_model(checkpoint))
            skills = reset_skills()
            planner = SkillPlanner(cell, skills, demonstration, {skill: model})
            if skill == "transport":  # transport starts after a push, as in a run
                skills.execute("push", skills.heuristic("push"))
            start_scene = session.ground_truth()
            parts = planner.problem(skill, start_scene)
            problem = parts.problem
            # The cell's prior (heuristic, half the samples around it, its trust margin) or none.
            prior = planner.prior(parts) if args.prior == "heuristic" else None
            tag = f"[{kind} {skill}]"
            row = {
                "kind": kind,
                "skill": skill,
                "checkpoint": str(checkpoint),
                "key_poses": len(problem.primitive.specs),
            }
            print(f"{tag} baseline ({args.baseline_candidates} candidates) ...", flush=True)
            row["baseline_candidates_per_s"] = baseline_candidates_per_s(
                model, problem, args.baseline_candidates
            )
            print(
                f"{tag} batched fp32 / bf16 / bf16 sharing the prefix ({args.candidates} candidates) ...",
                flush=True,
            )
            row["batched_fp32_candidates_per_s"] = batched_candidates_per_s(
                model, problem, args.candidates, bfloat16=False, share_prefix=False
            )
            row["batched_bf16_candidates_per_s"] = batched_candidates_per_s(
                reference, problem, args.candidates, bfloat16=True, share_prefix=False
            )
            row["reference_bf16_candidates_per_s"] = batched_candidates_per_s(
                reference, problem, args.candidates, bfloat16=True
            )
            row["shared_prefix_bf16_candidates_per_s"] = batched_candidates_per_s(
                planning, problem, args.candidates, bfloat16=True
            )
            print(f"{tag} plans, eager, reference path then today's (then on the pool) ...", flush=True)
            paths = [("reference", reference, None), ("eager", planning, None)]
            if pool is not None:
                paths.append(("pool", planning, pool))
            for path, network, on_pool in paths:
                row.update(
                    {
                        f"{path}_{key}": value
                        for key, value in plan_seconds(
                            network, problem, args.candidates, args.plan_repeats, on_pool, prior
                        ).items()
                    }
                )
            if args.compile:
                print(f"{tag} compiling ...", flush=True)
                started = time.perf_counter()
                planning.compile_propagation()
                batched_candidates_per_s(planning, problem, 64, bfloat16=True, repeats=1)
                row["compile_s"] = time.perf_counter() - started
                row["compiled_bf16_candidates_per_s"] = batched_candidates_per_s(
                    planning, problem, args.candidates, bfloat16=True
                )
                print(f"{tag} plans, compiled (after one untimed warm-up plan) ...", flush=True)
                # NB: the first plan recompiles for its batch shapes (a one-candidate prior, the
                # last chunk); a long-running executive pays that once, so it is not timed.
                plan(
                    planning,
                    problem,
                    optimiser="cem",
                    budget=Budget(samples=args.candidates, iterations=5),
                    seed=1,
                )
                row.update(
                    {
                        f"compiled_{key}": value
                        for key, value in plan_seconds(
                            planning, problem, args.candidates, args.plan_repeats, None, prior
                        ).items()
                    }
                )
            if skill not in sim_seconds:
                print(f"{tag} simulator cost of one candidate ...", flush=True)
                sim_times = []
                for _ in range(3):
                    skills = reset_skills()
                    if skill == "transport":
                        skills.execute("push", skills.heuristic("push"))
                    parameters = skills.heuristic(skill)
                    started = time.perf_counter()
                    skills.execute(skill, parameters)
                    sim_times.append(time.perf_counter() - started)
                sim_seconds[skill] = float(np.median(sim_times))
            row["simulator_s_per_candidate"] = sim_seconds[skill]
            fastest = max(v for k, v in row.items() if k.endswith("candidates_per_s"))
            row["simulator_over_gnn_cost_ratio"] = row["simulator_s_per_candidate"] * fastest
            rows.append(row)
    session.close()
    if pool is not None:
        pool.close()

    print()
    print(
        f"planning benchmark: {args.cell} seed {args.seed}, {args.threads} threads, {args.candidates} candidates, "
        f"prior {args.prior}"
    )
    print("candidates/s of the rollout, and the simulator's cost per candidate over the fastest GNN path:")
    print(
        "| model | skill | K | per-candidate loop | batched fp32 | batched bf16 | + shared prefix (reference path) "
        "| + fused, no gripper edges last round | + compiled | compile s | sim s/cand | sim/GNN |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for row in rows:
        compiled = f"{row['compiled_bf16_candidates_per_s']:.1f}" if "compile_s" in row else "-"
        compile_s = f"{row['compile_s']:.0f}" if "compile_s" in row else "-"
        print(
            f"| {row['kind']} | {row['skill']} | {row['key_poses']} | {row['baseline_candidates_per_s']:.1f} | "
            f"{row['batched_fp32_candidates_per_s']:.1f} | {row['batched_bf16_candidates_per_s']:.1f} | "
            f"{row['reference_bf16_candidates_per_s']:.1f} | "
            f"{row['shared_prefix_bf16_candidates_per_s']:.1f} | {compiled} | {compile_s} | "
            f"{row['simulator_s_per_candidate']:.2f} | {row['simulator_over_gnn_cost_ratio']:.0f} |"
        )
    print()
    paths = (
        ["reference", "eager"]
        + (["pool"] if pool is not None else [])
        + (["compiled"] if args.compile else [])
    )
    print(
        f"seconds per plan of {args.candidates} candidates, best (median) of {args.plan_repeats}, "
        f"paths {' / '.join(paths)}:"
    )
    pool_header = f" | RS / CEM speed-up of {args.workers} workers over eager" if pool is not None else ""
    print(
        f"| model | skill | random shooting | CEM | gradient descent | CEM speed-up over reference{pool_header} |"
    )
    print("|---|---|---|---|---|---|" + ("---|" if pool is not None else ""))
    for row in rows:
        cells = []
        for optimiser in OPTIMISERS:
            cells.append(
                " / ".join(
                    f"{row[f'{path}_{optimiser}_s_per_plan']:.2f} ({row[f'{path}_{optimiser}_s_per_plan_median']:.2f})"
                    for path in paths
                    if f"{path}_{optimiser}_s_per_plan" in row
                )
            )
        ratio = row["reference_cem_s_per_plan"] / row["eager_cem_s_per_plan"]
        pooled = ""
        if pool is not None:
            pooled = " | " + " / ".join(
                f"{row[f'eager_{o}_s_per_plan_median'] / row[f'pool_{o}_s_per_plan_median']:.2f}x"
                for o in ("random_shooting", "cem")
            )
        print(f"| {row['kind']} | {row['skill']} | {' | '.join(cells)} | {ratio:.2f}x{pooled} |")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")
    if args.figure:
        plan_time_figure(rows, paths, args.figure)
        print(f"figure written to {args.figure}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
