"""How much a model's prediction moves when the masses move, against how much the outcome does.

``dynamics_noise_floor.py`` measures the truth's side: each test episode re-simulated with
every object's density redrawn from the collection cell's ranges; half the mean pairwise MSE
between those outcomes is the variance over masses, the floor under any mass-blind model
(transport: 717 mm^2). This script measures the model's side on the same footing, with no
simulator: each test episode is rolled out ``--replicates`` times through the model with
every object's mass redrawn the same way (density uniform in the collection cell's range of
its role, times the recorded box's volume), and the model's spread is half the mean
pairwise MSE between those predicted outcomes, on the common basis (the recorded 64 points
per object moved by the predicted rigid transform, as Table 1 scores).

A model that uses mass as the simulator does has a spread near the floor; one that ignores
it, near zero (a mass-blind model is exactly zero: the check that the measurement works).
Printed per checkpoint: the spread's mean with a bootstrap 95 % interval over episodes, the
model's Table 1 MSE on the recorded masses, and the ratio spread / floor.

Usage::

    python benchmarks/mass_sensitivity.py --skill transport CHECKPOINT [CHECKPOINT ...]
        [--data data/transport/test] [--replicates 4] [--floor-mm2 717] [--json PATH]
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from models.dynamics.dataset import load_dataset  # noqa: E402
from models.dynamics.evaluation import bootstrap_mean, episode_errors, predicted_basis  # noqa: E402
from models.dynamics.metrics import mse_mm2  # noqa: E402

# The collection cell's density ranges (cell_configs/collection.yaml), kg/m^3, by role.
SHELF_BOX_DENSITY_KG_M3 = (50.0, 300.0)
ITEM_DENSITY_KG_M3 = (100.0, 400.0)
# The transport floor measured by dynamics_noise_floor.py (60 test episodes; benchmarks/README.md).
TRANSPORT_FLOOR_MM2 = 717.0


def redrawn_masses_kg(episode, rng: np.random.Generator) -> np.ndarray:
    """(M,) masses: each object's density drawn uniformly in its role's range, times its volume."""
    volume_m3 = np.prod(episode.object_sizes, axis=1)
    low = np.where(episode.object_is_item, ITEM_DENSITY_KG_M3[0], SHELF_BOX_DENSITY_KG_M3[0])
    high = np.where(episode.object_is_item, ITEM_DENSITY_KG_M3[1], SHELF_BOX_DENSITY_KG_M3[1])
    return (rng.uniform(low, high) * volume_m3).astype(episode.object_mass_kg.dtype)


def recorded_densities_kg_m3(episode) -> np.ndarray:
    """(M,) the recorded masses over the box volumes (a check that the ranges above hold)."""
    return episode.object_mass_kg / np.prod(episode.object_sizes, axis=1)


def spread_mm2(model, episode, replicates: int, rng: np.random.Generator) -> float:
    """Half the mean pairwise MSE (mm^2) between predicted outcomes under redrawn masses."""
    outcomes = [
        predicted_basis(model, dataclasses.replace(episode, object_mass_kg=redrawn_masses_kg(episode, rng)))
        for _ in range(replicates)
    ]
    pairs = [mse_mm2(a.reshape(-1, 3), b.reshape(-1, 3)) for a, b in itertools.combinations(outcomes, 2)]
    return float(np.mean(pairs)) / 2.0


def main() -> int:
    from models.dynamics.training import load_model

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("checkpoints", nargs="+", type=Path)
    parser.add_argument("--skill", required=True)
    parser.add_argument("--data", type=Path)
    parser.add_argument("--replicates", type=int, default=4)
    parser.add_argument("--floor-mm2", type=float, default=TRANSPORT_FLOOR_MM2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    if args.replicates < 2:
        parser.error("--replicates must be at least 2")
    data = args.data or Path(f"data/{args.skill}/test")
    _, episodes, _ = load_dataset(data, None, skill=args.skill)
    densities = np.concatenate([recorded_densities_kg_m3(e) for e in episodes])
    print(
        f"{len(episodes)} episodes of {data}; recorded densities {densities.min():.0f}-{densities.max():.0f} kg/m^3 "
        f"(redrawn in {SHELF_BOX_DENSITY_KG_M3} boxes, {ITEM_DENSITY_KG_M3} item)",
        flush=True,
    )
    results = {}
    for path in args.checkpoints:
        model = load_model(path)
        model.eval()
        rng = np.random.default_rng(args.seed)
        spreads, errors = [], []
        for number, episode in enumerate(episodes, 1):
            spreads.append(spread_mm2(model, episode, args.replicates, rng))
            errors.append(episode_errors(model, episode).mse_mm2)
            print(f"\r{path.name}: episode {number}/{len(episodes)}", end="", file=sys.stderr, flush=True)
        print(file=sys.stderr)
        mean, low, high = bootstrap_mean(np.array(spreads))
        uses_mass = bool(getattr(model.config, "mass_feature", False))
        results[path.name] = {
            "mass_feature": uses_mass,
            "spread_mm2": {"mean": mean, "low": low, "high": high},
            "test_mse_mm2": float(np.mean(errors)),
            "spread_over_floor": mean / args.floor_mm2,
        }
        print(
            f"{path.name} (mass feature: {uses_mass}): prediction spread over masses {mean:.1f} mm^2 "
            f"[{low:.1f}, {high:.1f}] = {mean / args.floor_mm2:.3f}x the outcome's ({args.floor_mm2:.0f}); "
            f"test MSE {np.mean(errors):.1f} mm^2",
            flush=True,
        )
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(
            json.dumps({"data": str(data), "replicates": args.replicates, "models": results}, indent=2)
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
