"""How well does a sweep model predict success? Held-out episodes, predicted against real tilt.

Usage:
  .venv/bin/python benchmarks/success_prediction.py --data data/sweep_band/train [--data ...] \\
      --checkpoints A.pt [B.pt ...] [--checkpoints C.pt ...] [--split test|all] [--json PATH]

For every episode of ``--split`` (default ``test``: index % 10 == 9) of the datasets, each
model rolls the episode out through its recorded key poses
(:func:`models.dynamics.evaluation.predicted_basis`); each shelf object's predicted final pose
is the rigid transform from its recorded local points to the predicted ones, and from it
its tilt and its box corners' protrusion out of the shelf's inner volume, as the cell's
success check measures them (:mod:`executive.success_check`; the shelf of the collection
cell at the episode's width, thresholds of ``cell_configs/collection.yaml``). Success: every
shelf object upright and inside. Several ``--checkpoints`` in one group form an ensemble
(their predicted violations averaged). Prints per group: episodes, real successes, the ROC
AUC of the predicted worst violation for real success, how many predicted successes are
real, and the median error of the worst shelf object's predicted tilt (deg).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

COLLECTION_CELL = ROOT / "cell_configs" / "collection.yaml"
SIGNS = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)


def auc(scores: np.ndarray, labels: np.ndarray) -> float | None:
    """ROC AUC of ``scores`` (higher = predicted positive) for boolean ``labels``; ties count
    half; None without both classes."""
    positive, negative = scores[labels], scores[~labels]
    if not len(positive) or not len(negative):
        return None
    greater = (positive[:, None] > negative[None, :]).sum()
    equal = (positive[:, None] == negative[None, :]).sum()
    return float((greater + 0.5 * equal) / (len(positive) * len(negative)))


def _verdicts(rotations, centres, sizes, shelf, max_tilt_deg, margin_m):
    """Per object: tilt (deg), protrusion (m) and violation (success check units)."""
    tilts, protrusions = [], []
    for rotation, centre, size in zip(rotations, centres, sizes):
        tilts.append(float(np.degrees(np.arccos(min(1.0, abs(rotation[2, 2]))))))
        protrusions.append(shelf.protrusion_m(centre + (SIGNS * np.asarray(size) / 2) @ rotation.T))
    tilts, protrusions = np.array(tilts), np.array(protrusions)
    violation = np.maximum(tilts - max_tilt_deg, 0) / max_tilt_deg + np.maximum(
        protrusions - margin_m, 0
    ) / max(margin_m, 1e-3)
    return tilts, protrusions, violation


def _fit(local: np.ndarray, points: np.ndarray):
    """Rotation (3, 3) and translation (3,) with points ~ local @ R.T + t (per object)."""
    import torch

    from models.dynamics.rigid import fit_rigid_transform

    rotation, translation = fit_rigid_transform(torch.tensor(local), torch.tensor(points))
    return rotation.numpy(), translation.numpy()


def evaluate(folders: list[str], groups: list[list[str]], split: str) -> list[dict]:
    import torch

    from executive.config.loading import load_cell
    from models.dynamics.dataset import load_dataset
    from models.dynamics.evaluation import predicted_basis
    from models.dynamics.training import load_model
    from skills.scene import ShelfGeometry

    torch.set_num_threads(1)
    cell = load_cell(COLLECTION_CELL).config
    limits = (cell.success.max_tilt_deg, cell.success.in_shelf_margin_m)
    episodes = [episode for folder in folders for episode in load_dataset(folder, split, skill="sweep")[1]]
    if not episodes:
        raise SystemExit(f"error: no {split} episodes in {', '.join(folders)}")
    rows = []
    for group in groups:
        models = [load_model(path, test_error=False) for path in group]
        real, predicted_violation, tilt_errors = [], [], []
        for episode in episodes:
            shelf = ShelfGeometry(
                position_in_world_m=tuple(cell.shelf.pose.position_in_world_m),
                yaw_rad=float(np.radians(cell.shelf.pose.yaw_deg)),
                width_m=float(episode.shelf_width_m),
                depth_m=cell.shelf.depth_m,
                inner_height_m=cell.shelf.inner_height_m,
            )
            shelf_objects = ~np.asarray(episode.object_is_item, dtype=bool)
            local = np.asarray(episode.object_local_particles, dtype=float)[shelf_objects]
            sizes = np.asarray(episode.object_sizes, dtype=float)[shelf_objects]
            true_final = np.asarray(episode.object_particles[-1], dtype=float)[shelf_objects]
            rotations, centres = zip(*(_fit(lp, tp) for lp, tp in zip(local, true_final)))
            true_tilt, _, true_violation = _verdicts(rotations, centres, sizes, shelf, *limits)
            real.append(bool(true_violation.max() == 0))
            violations, worst_tilts = [], []
            for model in models:
                with torch.no_grad():
                    basis = np.asarray(predicted_basis(model, episode), dtype=float)[shelf_objects]
                rotations, centres = zip(*(_fit(lp, pp) for lp, pp in zip(local, basis)))
                tilt, _, violation = _verdicts(rotations, centres, sizes, shelf, *limits)
                violations.append(violation.max())
                worst_tilts.append(tilt.max())
            predicted_violation.append(float(np.mean(violations)))
            tilt_errors.append(abs(float(np.mean(worst_tilts)) - float(true_tilt.max())))
        real_array, violation_array = np.array(real), np.array(predicted_violation)
        predicted_success = violation_array == 0
        rows.append(
            {
                "checkpoints": group,
                "episodes": len(episodes),
                "real_successes": int(real_array.sum()),
                "auc": auc(-violation_array, real_array),
                "predicted_successes": int(predicted_success.sum()),
                "predicted_and_real": int((predicted_success & real_array).sum()),
                "median_worst_tilt_error_deg": float(np.median(tilt_errors)),
            }
        )
        row = rows[-1]
        text = "n/a" if row["auc"] is None else f"{row['auc']:.3f}"
        print(
            f"{' + '.join(Path(p).name for p in group)}: {row['episodes']} episodes, {row['real_successes']} real "
            f"successes; AUC {text}; predicted successes {row['predicted_successes']} "
            f"({row['predicted_and_real']} real); worst tilt error median {row['median_worst_tilt_error_deg']:.1f} deg",
            flush=True,
        )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", action="append", required=True, help="a sweep dataset folder (repeatable)")
    parser.add_argument(
        "--checkpoints",
        nargs="+",
        action="append",
        required=True,
        help="one model or an ensemble (repeatable)",
    )
    parser.add_argument("--split", choices=["train", "validation", "test", "all"], default="test")
    parser.add_argument("--json", help="write the rows here")
    args = parser.parse_args()
    for path in [*args.data, *(p for group in args.checkpoints for p in group)]:
        if not Path(path).exists():
            print(f"error: {path}: no such file or folder", file=sys.stderr)
            raise SystemExit(2)
    rows = evaluate(args.data, args.checkpoints, None if args.split == "all" else args.split)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
