"""Prediction error against the number of training episodes (the paper's appendix plot).

For each model kind (default: the shipped reduced ``ours`` and the object-level baseline) and
each training-set size N, trains a model on the first N training episodes with the shipped
checkpoint's own configuration (read from ``models/checkpoints/{skill}_{kind}.pt``), the same
seed and the same time budget, then evaluates every model on the test set as Table 1 does
(the rollout's last frame, MSE in mm^2). On the default data the full training set is the
shipped checkpoint itself (``executive train`` with the same settings on all of it); with
``--data`` (a larger collection, e.g. ``executive collect --episodes 600``, which extends the
300-episode set with the same draws) every size, up to that set's full count, is trained. Trainings run ``--jobs`` at
a time, one thread each, and print a line as each one ends.

Usage::

    python benchmarks/training_set_size.py --skill push [--sizes 30,60,120] [--kinds ours,object]
        [--budget-s 600] [--jobs 2] [--out-dir out/training_size] [--floor-json PATH]
        [--json PATH] [--figure PATH]

``--floor-json``: the JSON of ``benchmarks/dynamics_noise_floor.py`` for the same skill,
drawn as the floor line in the figure.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from multiprocessing import get_context
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from dynamics_noise_floor import save_outputs  # noqa: E402

CHECKPOINTS = Path("models/checkpoints")


def _train_one(job: dict) -> dict:
    """Worker: one training run (one thread)."""
    import torch

    from models.dynamics.training import train

    torch.set_num_threads(1)
    started = time.perf_counter()
    figures = train(
        job["data"],
        skill=job["skill"],
        kind=job["kind"],
        out=job["out"],
        seed=job["seed"],
        time_budget_s=job["budget_s"],
        steps=10**9,  # this study's budget is its wall time, with the old early stopping
        patience=15,
        max_episodes=job["episodes"],
        progress=False,
        **job["overrides"],
    )
    return {**job, "figures": figures, "wall_s": time.perf_counter() - started}


def shipped_overrides(path: Path) -> dict:
    """The model settings of a shipped checkpoint, as :func:`models.dynamics.training.train` overrides."""
    import torch

    config = dict(torch.load(path, map_location="cpu", weights_only=True)["config"])
    config.pop("variant", None)  # set by the kind
    return config


def size_figure(results: dict, floor_mm2: float | None, path: Path):
    """A PNG (matplotlib, Agg): test MSE against training episodes, both on log scales, one
    line per model kind, with the mass floor where given. Returns the matplotlib ``Figure``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import NullLocator

    colours = {"ours": "tab:red", "object": "tab:blue", "robocraft": "tab:green", "ours_full": "tab:orange"}
    sizes = sorted({n for per_size in results.values() for n in per_size})
    figure = Figure(figsize=(6.0, 4.0), layout="constrained")
    FigureCanvasAgg(figure)
    axes = figure.add_subplot()
    for kind, per_size in results.items():
        episodes = sorted(per_size)
        axes.plot(
            episodes,
            [per_size[n] for n in episodes],
            marker="o",
            color=colours.get(kind, "black"),
            label=kind,
        )
    if floor_mm2:
        axes.axhline(floor_mm2, color="0.5", linewidth=2, label="mass floor")
    axes.set_xscale("log")
    axes.set_yscale("log")
    axes.set_xticks(sizes, [str(n) for n in sizes])
    axes.xaxis.set_minor_locator(NullLocator())  # only the sizes trained, labelled as numbers
    axes.set_xlabel("training episodes (log scale)")
    axes.set_ylabel("test MSE (mm$^2$, log scale)")
    axes.set_title("test MSE against training-set size", fontsize=10)
    axes.grid(which="both", color="0.92")
    axes.legend(fontsize=8)
    figure.savefig(path, dpi=110)
    return figure


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--skill", required=True, choices=["sweep", "push", "transport"])
    parser.add_argument("--sizes", default="30,60,120", help="training-set sizes below the full set")
    parser.add_argument("--kinds", default="ours,object")
    parser.add_argument("--budget-s", type=float, default=600.0, help="time budget per training")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--data", type=Path, help="training data (default data/SKILL/train)")
    parser.add_argument("--test", type=Path, help="test data (default data/SKILL/test)")
    parser.add_argument("--out-dir", type=Path, default=Path("out/training_size"))
    parser.add_argument("--floor-json", type=Path)
    parser.add_argument("--json", type=Path)
    parser.add_argument("--figure", type=Path)
    args = parser.parse_args()
    kinds = [kind for kind in args.kinds.split(",") if kind]
    sizes = sorted(int(size) for size in args.sizes.split(",") if size)
    data = args.data or Path("data") / args.skill / "train"
    test = args.test or Path("data") / args.skill / "test"
    from models.dynamics.dataset import load_dataset

    full = len(load_dataset(data, "train")[1])
    shipped_full = args.data is None  # the default data: its full set is the shipped checkpoint
    if shipped_full and any(size >= full for size in sizes):
        parser.error(
            f"--sizes must lie below the full training set ({full} episodes: the shipped checkpoint)"
        )
    if any(size > full for size in sizes):
        parser.error(f"--sizes must not exceed the training set ({full} episodes)")
    rows = [*sizes, full] if shipped_full else sizes
    args.out_dir.mkdir(parents=True, exist_ok=True)
    jobs = []
    for kind in kinds:
        shipped = CHECKPOINTS / f"{args.skill}_{kind}.pt"
        if not shipped.exists():
            parser.error(f"no shipped checkpoint {shipped}")
        overrides = shipped_overrides(shipped)
        for size in sizes:
            out = args.out_dir / f"{args.skill}_{kind}_{size}.pt"
            jobs.append(dict(data=str(data), skill=args.skill, kind=kind, out=str(out), seed=args.seed,
                             budget_s=args.budget_s, episodes=size, overrides=overrides))  # fmt: skip
    print(
        f"{len(jobs)} trainings, {args.jobs} at a time, one thread each, budget {args.budget_s:g} s each",
        flush=True,
    )
    with get_context("spawn").Pool(args.jobs) as pool:
        for done, result in enumerate(pool.imap_unordered(_train_one, jobs), 1):
            figures = result["figures"]
            print(f"[{done}/{len(jobs)}] {result['kind']} on {result['episodes']} episodes: {figures['epochs']} epochs, "
                  f"{figures['train_time_s']:.0f} s, validation {figures['best_validation_loss']:.4f}", flush=True)  # fmt: skip
    import torch

    from models.dynamics.evaluation import episode_errors
    from models.dynamics.training import load_model

    episodes = load_dataset(test)[1]
    results: dict[str, dict[int, float]] = {kind: {} for kind in kinds}
    epochs: dict[tuple[str, int], int] = {}
    for kind in kinds:
        for size in rows:
            path = (
                CHECKPOINTS / f"{args.skill}_{kind}.pt"
                if shipped_full and size == full
                else args.out_dir / f"{args.skill}_{kind}_{size}.pt"
            )
            model = load_model(path, test_error=False)
            with torch.no_grad():
                results[kind][size] = float(np.mean([episode_errors(model, e).mse_mm2 for e in episodes]))
            epochs[(kind, size)] = model.figures["epochs"]  # load_model attaches the training run
    print(f"\n{args.skill}: test MSE (mm^2, {len(episodes)} test episodes) against training episodes "
          f"(budget {args.budget_s:g} s, seed {args.seed}; {data}"
          f"{f'; {full}: the shipped checkpoint' if shipped_full else ''})")  # fmt: skip
    print("| train episodes | " + " | ".join(f"{kind} MSE mm^2 (epochs)" for kind in kinds) + " |")
    print("|---|" + "---|" * len(kinds))
    for size in rows:
        print(
            f"| {size} | " + " | ".join(f"{results[k][size]:.1f} ({epochs[(k, size)]})" for k in kinds) + " |"
        )
    floor = json.loads(args.floor_json.read_text())["floor_mm2"]["mean"] if args.floor_json else None
    if floor is not None:
        print(f"(the outcome's variance over the hidden masses: {floor:.1f} mm^2)")
    summary = {"skill": args.skill, "mse_mm2": results, "floor_mm2": floor, "budget_s": args.budget_s,
               "epochs": {f"{k}_{n}": e for (k, n), e in epochs.items()}}  # fmt: skip
    save_outputs(args.json, summary, args.figure, lambda path: size_figure(results, floor, path))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
