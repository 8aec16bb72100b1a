"""The irreducible part of Table 1's error: how much of a skill's outcome the hidden masses decide.

The collection draws every object's density uniformly (the collection cell: shelf boxes
50-300 kg/m^3, the item 100-400 kg/m^3), and no dynamics model sees it: the particle models'
nodes carry positions, offsets from the object's centre, object ids and dynamic/static
flags; the object-level model's, centres, sizes and orientations. For one visible start scene
and one parameter vector the recorded outcome Y is therefore one draw from a distribution
over masses, and no mass-blind model predicts it better on average than that
distribution's mean: its expected MSE is at least the outcome's variance over masses,
E||Y - E[Y]||^2 = E||Y - Y'||^2 / 2 for two independent draws Y and Y'. That variance is
this script's floor. It is a lower bound of the irreducible error: whatever else the models
do not see (velocities, contact state) only adds to it.

For each episode of a test set (the draws of ``executive collect --seed 1``, as Table 1) the
episode is run ``--replicates`` times in the simulator through ``executive collect``'s own
episode code: replicate 0 with the recorded densities, checked against the recorded
outcome (the simulator is deterministic; the largest particle difference is printed), and
the others with every object's density redrawn from the collection cell's ranges, from the
moment the recorded skill starts (transport's preceding push runs with the recorded ones);
the start scene, sizes and parameters are unchanged. Per episode the floor is half the
mean pairwise MSE between the replicates' last frames (mm^2, Table 1's definition: mean
over particles and coordinates). Printed: the floor's mean with a bootstrap 95 % interval
over episodes, against the shipped models' Table 1 MSE on the same episodes, and what
the bar "ours at most a third of object-level's MSE" would need.

Usage::

    python benchmarks/dynamics_noise_floor.py --skill push [--data data/push/test] [--episodes 60]
        [--replicates 4] [--workers 2] [--json PATH] [--figure PATH]
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from multiprocessing import get_context
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from executive import collect  # noqa: E402
from executive.config.loading import load_cell  # noqa: E402
from models.dynamics.evaluation import bootstrap_mean  # noqa: E402
from models.dynamics.metrics import mse_mm2  # noqa: E402

COLLECTION_CELL = "cell_configs/collection.yaml"
MODELS = ("ours", "ours_full", "robocraft", "object")


class DensityRedraw:
    """``before_skill`` hook: gives every object the density ``unit[k]`` of the way through its
    range in the collection cell (``set_densities`` of the session's simulator, which
    ``executive collect`` hands the hook: mass and inertia scaled, the state kept; the
    worker's next reset restores the seed's own).

    ``unit``: one value in [0, 1] per scene object, in the scene's order.
    """

    def __init__(self, unit: tuple[float, ...]):
        self.unit = unit

    def __call__(self, sim) -> None:
        config = sim.cell.config
        shelf_choices = iter(config.shelf_objects.objects)
        densities = {}
        for placed, unit in zip(sim.scene_sample.objects, self.unit, strict=False):
            choice = config.table_item.object if placed.spec.role == "item" else next(shelf_choices)
            if choice.random_box is None:
                raise ValueError(f"{placed.spec.name}: only random boxes have a density range")
            low, high = choice.random_box.density_kg_m3.min, choice.random_box.density_kg_m3.max
            densities[placed.spec.name] = low + unit * (high - low)
        sim.set_densities(densities)


def replicate(task: tuple) -> dict:
    """Runs one replicate (worker side): ``task`` = (episode plan, replicate, units or None)."""
    plan, number, unit = task
    record = collect._run_episode(plan, before_skill=DensityRedraw(unit) if unit is not None else None)
    final = record["object_particles"][-1] if record["status"] == "ok" else None
    return {"index": plan.index, "replicate": number, "reason": record["reason"], "final": final}


def model_errors(skill: str, episodes: list, checkpoint_dir: Path) -> dict[str, dict[int, float]]:
    """Table 1's per-episode MSE (mm^2) of each shipped model present."""
    from models.dynamics.evaluation import episode_errors
    from models.dynamics.training import load_model

    errors = {}
    for kind in MODELS:
        path = checkpoint_dir / f"{skill}_{kind}.pt"
        if path.exists():
            model = load_model(path, test_error=False)
            errors[kind] = {episode.index: episode_errors(model, episode).mse_mm2 for episode in episodes}
    return errors


def floor_figure(rows: list[dict], errors: dict, path: Path):
    """A PNG (matplotlib, Agg): per test episode, sorted by its floor, the floor as a grey
    bar and each model's MSE as a ring, on a log scale. Returns the matplotlib ``Figure``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    colours = {"ours": "tab:red", "ours_full": "tab:orange", "robocraft": "tab:green", "object": "tab:blue"}
    rows = sorted(rows, key=lambda row: row["floor_mm2"])
    positions = np.arange(len(rows))
    figure = Figure(figsize=(max(6.0, 1.5 + 0.14 * len(rows)), 4.0), layout="constrained")
    FigureCanvasAgg(figure)
    axes = figure.add_subplot()
    axes.bar(
        positions, [row["floor_mm2"] for row in rows], width=0.7, color="0.75", label="floor (mass variance)"
    )
    for kind, per_episode in errors.items():
        shown = [
            (x, per_episode[row["index"]]) for x, row in zip(positions, rows) if row["index"] in per_episode
        ]
        axes.scatter(
            [x for x, _ in shown],
            [value for _, value in shown],
            s=22,
            facecolors="none",
            edgecolors=colours.get(kind, "black"),
            linewidths=1.5,
            label=f"{kind} MSE",
        )
    axes.set_yscale("log")
    axes.set_xticks(positions, [str(row["index"]) for row in rows], fontsize=6, rotation=90)
    axes.set_xlabel("test episode (sorted by its floor)")
    axes.set_ylabel("MSE of the last frame (mm$^2$, log scale)")
    axes.set_title("per test episode: the mass floor and each model's MSE", fontsize=10)
    axes.legend(loc="best", fontsize=8)
    figure.savefig(path, dpi=110)
    return figure


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--skill", required=True, choices=["sweep", "push", "transport"])
    parser.add_argument("--data", type=Path, help="the test set (default data/SKILL/test)")
    parser.add_argument("--seed", type=int, default=1, help="the seed the test set was collected with")
    parser.add_argument("--episodes", type=int, default=60, help="the first N episode indices")
    parser.add_argument(
        "--replicates", type=int, default=4, help="runs per episode (1 recorded + N-1 redrawn)"
    )
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--checkpoint-dir", type=Path, default=Path("models/checkpoints"))
    parser.add_argument("--json", type=Path)
    parser.add_argument("--figure", type=Path)
    args = parser.parse_args()
    if args.replicates < 2:
        parser.error("--replicates must be at least 2")
    from tqdm import tqdm

    from models.dynamics.dataset import load_dataset

    data = args.data or Path("data") / args.skill / "test"
    root, recorded, _ = load_dataset(data)
    if int(root["seed"]) != args.seed or root["skill"] != args.skill:
        parser.error(
            f"{data} holds {root['skill']} episodes of seed {root['seed']}, not {args.skill} of seed {args.seed}"
        )
    particles = int(root["particles_per_object"])
    recorded = {episode.index: episode for episode in recorded if episode.index < args.episodes}
    cell = load_cell(COLLECTION_CELL)
    tasks = []
    for index in sorted(recorded):
        spread = root.get("near_heuristic_spread", "wide")
        plan = collect.plan_episode(
            cell,
            args.skill,
            args.seed,
            index,
            float(root.get("near_heuristic_fraction", 0.0)),
            spread.decode() if isinstance(spread, bytes) else str(spread),
        )
        for number in range(args.replicates):
            unit = None
            if number:
                unit = tuple(
                    float(u) for u in np.random.default_rng([args.seed, index, number]).uniform(size=8)
                )
            tasks.append((plan, number, unit))
    finals: dict[int, dict[int, np.ndarray]] = {index: {} for index in recorded}
    reasons = []
    initargs = (COLLECTION_CELL, args.skill, args.seed, particles)
    with get_context("fork").Pool(args.workers, initializer=collect._worker_init, initargs=initargs) as pool:
        for result in tqdm(
            pool.imap_unordered(replicate, tasks), total=len(tasks), desc=f"replicates {args.skill}"
        ):
            if result["final"] is None:
                reasons.append(
                    f"episode {result['index']} replicate {result['replicate']}: {result['reason']}"
                )
            else:
                finals[result["index"]][result["replicate"]] = result["final"]
    rows, determinism_m = [], []
    for index, runs in finals.items():
        if 0 in runs:
            determinism_m.append(float(np.abs(runs[0] - recorded[index].object_particles[-1]).max()))
        if len(runs) < args.replicates:
            continue
        pairs = [
            mse_mm2(runs[a].reshape(-1, 3), runs[b].reshape(-1, 3))
            for a, b in itertools.combinations(sorted(runs), 2)
        ]
        replay = mse_mm2(runs[0].reshape(-1, 3), recorded[index].object_particles[-1].reshape(-1, 3))
        rows.append({"index": index, "floor_mm2": float(np.mean(pairs)) / 2, "replay_mse_mm2": replay})
    for line in reasons:
        print("skipped:", line)
    if not rows:
        print("no episode has all its replicates")
        return 1
    kept = [recorded[row["index"]] for row in rows]
    errors = model_errors(args.skill, kept, args.checkpoint_dir)
    floor = np.array([row["floor_mm2"] for row in rows])
    _, low, high = bootstrap_mean(floor)
    replayed = np.array([row["replay_mse_mm2"] for row in rows])
    print(f"\n{args.skill}: {len(rows)} episodes with {args.replicates} replicates each; replicate 0 (the recorded "
          f"densities) against the recorded outcome: largest particle difference {max(determinism_m) * 1000:.3g} mm; "
          f"{int((replayed > 1.0).sum())} episodes differ by more than 1 mm^2 (mean {replayed.mean():.1f} mm^2)")  # fmt: skip
    print("\n| | MSE mm^2 (mean [95 % CI]) | floor / it |")
    print("|---|---|---|")
    print(f"| floor: variance over masses | {floor.mean():.1f} [{low:.1f}, {high:.1f}] | 1.00 |")
    summary = {"skill": args.skill, "episodes": len(rows), "replicates": args.replicates,
               "determinism_max_m": max(determinism_m), "floor_mm2": {"mean": floor.mean(), "ci95": [low, high]},
               "models": {}, "per_episode": rows, "skipped": reasons}  # fmt: skip
    for kind, per_episode in errors.items():
        values = np.array([per_episode[row["index"]] for row in rows])
        _, m_low, m_high = bootstrap_mean(values)
        print(
            f"| {kind} | {values.mean():.1f} [{m_low:.1f}, {m_high:.1f}] | {floor.mean() / values.mean():.2f} |"
        )
        summary["models"][kind] = {
            "mse_mm2": values.mean(),
            "ci95": [m_low, m_high],
            "per_episode": values.tolist(),
        }
    if "object" in errors:
        third = summary["models"]["object"]["mse_mm2"] / 3
        verdict = "below" if high < third else ("above" if low > third else "around")
        print(f"\nThe bar needs ours <= object-level / 3 = {third:.1f} mm^2; the floor is {verdict} it "
              f"({floor.mean() / third:.2f}x).")  # fmt: skip
        summary["object_third_mm2"] = third
    save_outputs(args.json, summary, args.figure, lambda path: floor_figure(rows, errors, path))
    return 0


def save_outputs(json_path: Path | None, summary: dict, figure_path: Path | None, draw) -> None:
    """Writes ``summary`` as JSON and ``draw(figure_path)``'s figure, each where a path is given."""
    if json_path:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps(summary, indent=1, default=float))
    if figure_path:
        figure_path.parent.mkdir(parents=True, exist_ok=True)
        draw(figure_path)
        print(f"figure: {figure_path}")


if __name__ == "__main__":
    raise SystemExit(main())
