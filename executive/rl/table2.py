"""Table 2's model-free rows: a trained policy per cell and method, scored as ``bench control``
scores every method.

:func:`policy_trials` loads ``POLICIES/CELL_ID/METHOD`` (:func:`policy_folder`; the folder
``executive rl train --out`` wrote), evaluates it on the given scene seeds with its deterministic
action (:func:`executive.rl.evaluation.evaluate`: the same final goal and metrics as the planned
methods) and returns :class:`executive.cell.control_benchmark.TrialResult` rows for the
benchmark's summary and tables.
"""

from __future__ import annotations

from pathlib import Path

from executive.cell.control_benchmark import TrialResult
from executive.config.loading import LoadedCell

DEFAULT_POLICIES_DIR = Path("models/policies")


class PolicyError(Exception):
    """A model-free baseline has no usable trained policy for a cell."""


def policy_folder(policies_dir: Path, cell: LoadedCell, method: str) -> Path:
    """Where ``method``'s trained policy for ``cell`` lives: ``POLICIES/CELL_ID/METHOD``."""
    return Path(policies_dir) / cell.config.cell_id / method


def policy_trials(
    cell: LoadedCell, method: str, seeds: list[int], policies_dir, progress
) -> list[TrialResult]:
    """The trials of ``method``'s trained policy for ``cell`` on ``seeds``.

    Raises:
        PolicyError: No usable policy there (missing, another method's, trained on another cell
            or for other observations), or a seed outside the evaluation seeds.
    """
    from executive.rl.evaluation import evaluate, load_policy
    from executive.rl.seeds import SeedError
    from executive.rl.training import TrainingError

    folder = policy_folder(policies_dir or DEFAULT_POLICIES_DIR, cell, method)
    try:
        policy = load_policy(folder)
        if policy.provenance.get("method") != method:
            raise PolicyError(f"{folder} holds a {policy.provenance.get('method')!r} policy, not {method!r}")
        episodes = evaluate(policy, cell.path, seeds, progress=lambda line: None)
    except (TrainingError, SeedError) as error:
        raise PolicyError(
            f"{method}: {error} (train one: executive rl train --method {method} --cell {cell.path} --out {folder})"
        ) from None
    results = []
    for episode in episodes:
        trial = TrialResult(
            cell.config.cell_id,
            method,
            episode.seed,
            episode.success,
            episode.item_stowed,
            episode.mse_mm2,
            episode.emd_mm,
            episode.cd_mm,
            statuses=dict(episode.skills),
            decisions={skill: method for skill in episode.skills},
        )
        results.append(trial)
        progress(
            f"{trial.cell} {method} seed {trial.seed}: "
            f"{'SUCCESS' if trial.success else ('item stowed' if trial.item_stowed else 'failed')} "
            f"MSE {trial.mse_mm2:.0f} mm^2, {episode.env_steps} env steps {trial.statuses}"
        )
    return results
