"""The training protocol of a shipped baseline: a learning-rate sweep, then the best at full budget.

:func:`run_protocol` does, for one method on one cell:

1. **Sweep**: one run per rate of :data:`executive.rl.methods.LEARNING_RATE_SWEEP`, each to a
   quarter of the method's budget (``WORK/CELL_ID/METHOD/lr_RATE``, training seed 100).
2. **Choose**: each run's policy at the quarter budget (its checkpoint there) is scored on
   the validation scenes (:data:`executive.rl.seeds.VALIDATION_SEEDS`, training-range scenes,
   never an evaluation seed) by the mean final-state MSE against the goal; the lowest wins.
3. **Full budget**: the winner's run is resumed to the method's full budget (its first
   quarter is the sweep run itself: same seed, settings and, for SAC, buffer size).
4. **Ship**: the policy, its normaliser, its provenance (with the sweep added under
   ``selection``), its episode logs and a learning-curve figure of the sweep and the full
   run go to ``SHIP/CELL_ID/METHOD/``, the folder ``executive bench control`` reads.

Every step is resumable: a sweep run already at its budget is not trained again, and the
sweep's scores are kept in ``WORK/CELL_ID/METHOD/sweep.json`` (a rerun after the winner went
on to the full budget reuses them instead of scoring the full run against quarter runs).

Lifecycle: ``run_protocol(...)`` blocks until the method is shipped (hours; a Ctrl-C stops
the current training, which saves its state, and a rerun continues).
"""

from __future__ import annotations

import json
import math
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from executive.cell.report import write_json_atomically
from executive.rl.curves import plot_curves, read_curve
from executive.rl.evaluation import evaluate, load_policy
from executive.rl.methods import LEARNING_RATE_SWEEP, METHODS, Method
from executive.rl.seeds import VALIDATION_SEEDS, describe
from executive.rl.training import (
    MONITOR_FILE,
    NORMALISER_FILE,
    POLICY_FILE,
    PROVENANCE_FILE,
    TrainingRequest,
    read_provenance,
    train,
)

PROTOCOL_SEED = 100  # the training seed of every protocol run
SWEEP_FILE = "sweep.json"
CURVE_FILE = "learning_curve.png"


def rate_name(rate: float) -> str:
    """``1e-4`` for 0.0001: the folder name's spelling of a learning rate."""
    mantissa, exponent = f"{rate:.0e}".split("e")
    return f"{mantissa}e{int(exponent)}"


def quarter_budget(method: Method) -> int:
    """The sweep's budget: a quarter of the method's, rounded up (environment steps)."""
    return math.ceil(method.default_steps / 4)


def sweep_folder(work: Path, cell_id: str, method: str, rate: float) -> Path:
    return work / cell_id / method / f"lr_{rate_name(rate)}"


@dataclass(frozen=True)
class SweepPoint:
    """One learning rate of the sweep, scored at the quarter budget.

    Attributes:
        learning_rate: The rate.
        folder: Its run's folder.
        env_steps: The environment steps of the scored checkpoint.
        validation_mse_mm2: Mean final-state MSE on the validation scenes (mm^2).
        validation_success_rate: The success rate there.
    """

    learning_rate: float
    folder: str
    env_steps: int
    validation_mse_mm2: float
    validation_success_rate: float


def _quarter_checkpoint(folder: Path) -> Path:
    """The run's state at the end of its first segment (the sweep's quarter budget)."""
    provenance = read_provenance(folder)
    first = int(provenance["segments"][0]["to_step"])
    return folder / "checkpoints" / f"step_{first:09d}"


def _train_to(
    method: Method,
    cell_path: Path,
    folder: Path,
    steps: int,
    rate: float,
    envs: int,
    progress: Callable[[str], None],
) -> None:
    resume = (folder / POLICY_FILE).exists()
    if resume and int(read_provenance(folder)["env_steps"]) >= steps:
        progress(f"{folder}: already at {steps} environment steps")
        return
    train(
        TrainingRequest(
            method=method.name,
            cell_path=cell_path,
            out=folder,
            steps=steps,
            seed=PROTOCOL_SEED,
            envs=envs,
            learning_rate=rate,
            resume=resume,
            command=(
                f"executive rl train --method {method.name} --cell {cell_path} --out {folder} --steps {steps} "
                f"--seed {PROTOCOL_SEED} --learning-rate {rate_name(rate)} --envs {envs}"
                + (" --resume" if resume else "")
            ),
        ),
        progress,
    )


def _score(cell_path: Path, folder: Path, progress: Callable[[str], None]) -> SweepPoint:
    checkpoint = _quarter_checkpoint(folder)
    policy = load_policy(checkpoint)
    results = evaluate(policy, cell_path, list(VALIDATION_SEEDS), progress, seed_range=VALIDATION_SEEDS)
    return SweepPoint(
        learning_rate=float(policy.provenance["learning_rate"]),
        folder=str(folder),
        env_steps=int(policy.provenance["env_steps"]),
        validation_mse_mm2=float(np.mean([r.mse_mm2 for r in results])),
        validation_success_rate=float(np.mean([r.success for r in results])),
    )


def run_protocol(
    method_name: str,
    cell_path: Path,
    cell_id: str,
    work: Path,
    ship: Path,
    envs: int = 2,
    progress: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Runs the protocol (module docstring) for one method; returns the selection record."""
    method = METHODS[method_name]
    quarter = quarter_budget(method)
    record_path = work / cell_id / method.name / SWEEP_FILE
    record = json.loads(record_path.read_text()) if record_path.exists() else {}
    points: list[SweepPoint] = []
    for rate in LEARNING_RATE_SWEEP:
        folder = sweep_folder(work, cell_id, method.name, rate)
        kept = record.get("points", {}).get(rate_name(rate))
        if kept is not None:
            points.append(SweepPoint(**kept))
            continue
        _train_to(method, cell_path, folder, quarter, rate, envs, progress)
        progress(f"scoring {folder} at its quarter budget on validation scenes {describe(VALIDATION_SEEDS)}")
        points.append(_score(cell_path, folder, progress))
        record = {
            "method": method.name,
            "cell_id": cell_id,
            "validation_seeds": describe(VALIDATION_SEEDS),
            "quarter_budget": quarter,
            "criterion": "lowest mean final-state MSE (mm^2) on the validation scenes at the quarter budget",
            "points": {rate_name(p.learning_rate): vars(p) for p in points},
        }
        write_json_atomically(record_path, record)
    best = min(points, key=lambda p: p.validation_mse_mm2)
    record["chosen_learning_rate"] = best.learning_rate
    write_json_atomically(record_path, record)
    progress(
        "sweep: "
        + ", ".join(f"lr {rate_name(p.learning_rate)} {p.validation_mse_mm2:.0f} mm^2" for p in points)
        + f"; full budget for lr {rate_name(best.learning_rate)}"
    )
    winner = Path(best.folder)
    _train_to(method, cell_path, winner, method.default_steps, best.learning_rate, envs, progress)
    _ship(method, cell_id, winner, [Path(p.folder) for p in points], record, ship / cell_id / method.name)
    progress(f"shipped {ship / cell_id / method.name}")
    return record


def _ship(
    method: Method, cell_id: str, winner: Path, runs: list[Path], record: dict[str, Any], out: Path
) -> None:
    out.mkdir(parents=True, exist_ok=True)
    for name in (POLICY_FILE, NORMALISER_FILE):
        shutil.copyfile(winner / name, out / name)
    (out / "logs").mkdir(exist_ok=True)
    for log in (winner / "logs").glob(f"*.{MONITOR_FILE}"):
        shutil.copyfile(log, out / "logs" / log.name)
    provenance = read_provenance(winner)
    provenance["selection"] = record
    write_json_atomically(out / PROVENANCE_FILE, provenance)
    plot_learning_curve(method, cell_id, winner, runs, out / CURVE_FILE)


def plot_learning_curve(method: Method, cell_id: str, winner: Path, runs: list[Path], path: Path) -> None:
    """The shipped learning-curve figure: every sweep run's episodes, the winner's marked
    (shipped), against environment steps (the method's unit)."""
    curves = [
        read_curve(
            run,
            f"lr {rate_name(read_provenance(run)['learning_rate'])}"
            + (" (shipped)" if run == winner else ""),
        )
        for run in runs
    ]
    unit = "primitive executions" if method.environment == "primitive" else "control steps"
    plot_curves(curves, path, f"{method.name} on {cell_id}", unit)
