"""Scoring a trained policy on the evaluation seeds: the paper's final-state metrics and success.

:func:`evaluate` runs one episode per scene seed with the policy's deterministic action
(observations normalised by the statistics saved with it) and reports, per seed, the
final-state MSE (mm^2), EMD and Chamfer distance (mm) against the episode's goal
(:mod:`executive.rl.final_goal`, as ``executive bench control`` scores every method), the
cell's success check and the item's part of it, the episode's return and length.

Lifecycle: :func:`load_policy` once, then :func:`evaluate` (it opens the cell once and resets
it per seed).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from executive.rl.dependencies import require
from executive.rl.methods import METHODS
from executive.rl.seeds import EVALUATION_SEEDS, SeedError, describe
from executive.rl.training import NORMALISER_FILE, POLICY_FILE, TrainingError, read_provenance

sb3 = require("stable_baselines3")
sb3_vec_env = require("stable_baselines3.common.vec_env")
gymnasium = require("gymnasium")


@dataclass(frozen=True)
class LoadedPolicy:
    """A policy folder as :func:`load_policy` read it.

    Attributes:
        folder: Where it was read from.
        model: The stable-baselines3 model.
        provenance: Its ``provenance.json``.
    """

    folder: Path
    model: Any
    provenance: dict[str, Any]


@dataclass(frozen=True)
class EpisodeResult:
    """One evaluation episode.

    Attributes:
        seed: The scene seed.
        success: The cell's success check on the final scene.
        item_stowed: The item's part of it.
        mse_mm2: Final-state MSE against the goal (mm^2).
        emd_mm: Final-state EMD (mm).
        cd_mm: Final-state Chamfer distance (mm).
        episode_return: The sum of the environment's rewards.
        env_steps: Steps the episode took.
        wall_time_s: Its wall time.
        skills: Primitive-level only: each run skill's execution state.
    """

    seed: int
    success: bool
    item_stowed: bool
    mse_mm2: float
    emd_mm: float
    cd_mm: float
    episode_return: float
    env_steps: int
    wall_time_s: float
    skills: dict[str, str] = field(default_factory=dict)


def load_policy(folder: Path) -> LoadedPolicy:
    """Reads a folder ``executive rl train`` wrote (its output folder or a checkpoint in it).

    Raises:
        TrainingError: No provenance or policy there, or an unknown method.
    """
    provenance = read_provenance(folder)
    method = METHODS.get(provenance.get("method"))
    if method is None:
        raise TrainingError(f"{folder}: unknown method {provenance.get('method')!r}")
    for name in (POLICY_FILE, NORMALISER_FILE):
        if not (folder / name).is_file():
            raise TrainingError(f"{folder}: no {name}")
    model = getattr(sb3, method.algorithm).load(str(folder / POLICY_FILE), device="cpu")
    return LoadedPolicy(folder, model, provenance)


def evaluate(
    policy: LoadedPolicy,
    cell_path: Path,
    seeds: list[int],
    progress: Callable[[str], None] = print,
    seed_range: range = EVALUATION_SEEDS,
) -> list[EpisodeResult]:
    """Runs ``policy`` once per scene seed of ``seeds`` on the cell file ``cell_path``.

    ``seed_range`` is where the seeds must lie: the evaluation seeds, or the validation
    seeds a learning-rate sweep scores on (:data:`executive.rl.seeds.VALIDATION_SEEDS`).

    Raises:
        SeedError: A seed outside ``seed_range``.
        TrainingError: The policy was trained on another cell, or for other observations.
    """
    import executive.rl.registration  # noqa: F401 - the ids
    from executive.rl.envs import loaded

    outside = [seed for seed in seeds if seed not in seed_range]
    if outside:
        kind = "evaluation" if seed_range == EVALUATION_SEEDS else "these"
        raise SeedError(f"{kind} seeds lie in {describe(seed_range)} (got {outside[0]})")
    cell = loaded(cell_path)
    trained_on = policy.provenance.get("cell_id")
    if trained_on != cell.config.cell_id:
        raise TrainingError(
            f"{policy.folder} was trained on cell {trained_on!r}, not {cell.config.cell_id!r} (one policy per cell)"
        )
    env = gymnasium.make(policy.provenance["env_id"], cell=cell)
    try:
        if env.observation_space.shape != policy.model.observation_space.shape:
            raise TrainingError(
                f"{policy.folder}: the policy takes observations of shape {policy.model.observation_space.shape}, "
                f"the environment gives {env.observation_space.shape}"
            )
        normaliser = sb3_vec_env.VecNormalize.load(
            str(policy.folder / NORMALISER_FILE), sb3_vec_env.DummyVecEnv([lambda: env])
        )
        normaliser.training, normaliser.norm_reward = False, False
        results = []
        for seed in seeds:
            result = _episode(policy, env, normaliser, seed)
            results.append(result)
            progress(
                f"{cell.config.cell_id} {policy.provenance['method']} seed {seed}: "
                f"{'SUCCESS' if result.success else ('item stowed' if result.item_stowed else 'failed')} "
                f"MSE {result.mse_mm2:.0f} mm^2, EMD {result.emd_mm:.1f} mm, CD {result.cd_mm:.1f} mm, "
                f"return {result.episode_return:.1f}, {result.env_steps} steps, {result.wall_time_s:.1f} s"
                + (f" {result.skills}" if result.skills else "")
            )
    finally:
        env.close()
    return results


def _episode(policy: LoadedPolicy, env: Any, normaliser: Any, seed: int) -> EpisodeResult:
    started = time.perf_counter()
    observation, _ = env.reset(seed=seed)
    total, steps, skills = 0.0, 0, {}
    while True:
        action, _ = policy.model.predict(normaliser.normalize_obs(observation), deterministic=True)
        observation, reward, terminated, truncated, info = env.step(action)
        total += float(reward)
        steps += 1
        if "skill" in info:
            skills[info["skill"]] = info["execution_state"]
        if terminated or truncated:
            break
    return EpisodeResult(
        seed=seed,
        success=bool(info["success"]),
        item_stowed=bool(info["item_stowed"]),
        mse_mm2=float(info["final_mse_mm2"]),
        emd_mm=float(info["final_emd_mm"]),
        cd_mm=float(info["final_cd_mm"]),
        episode_return=total,
        env_steps=steps,
        wall_time_s=time.perf_counter() - started,
        skills=skills,
    )


def summarise(results: list[EpisodeResult]) -> dict[str, Any]:
    """Mean and standard deviation of each metric, success and item-stowed rates, the seeds."""

    def spread(values: list[float]) -> dict[str, float]:
        return {"mean": float(np.mean(values)), "std": float(np.std(values))}

    return {
        "episodes": len(results),
        "seeds": [r.seed for r in results],
        "success_rate": float(np.mean([r.success for r in results])),
        "item_stowed_rate": float(np.mean([r.item_stowed for r in results])),
        "mse_mm2": spread([r.mse_mm2 for r in results]),
        "mse_1000_mm2": spread([r.mse_mm2 / 1000.0 for r in results]),
        "emd_mm": spread([r.emd_mm for r in results]),
        "cd_mm": spread([r.cd_mm for r in results]),
        "episode_return": spread([r.episode_return for r in results]),
    }


def report(policy: LoadedPolicy, cell_path: Path, results: list[EpisodeResult]) -> dict[str, Any]:
    """The evaluation as plain data (``executive rl eval --report``)."""
    provenance = policy.provenance
    return {
        "policy": str(policy.folder),
        "method": provenance["method"],
        "cell": str(cell_path),
        "cell_id": provenance["cell_id"],
        "trained": {
            key: provenance.get(key)
            for key in ("env_steps", "wall_time_s", "seed", "commit", "learning_rate", "envs")
        },
        "summary": summarise(results),
        "episodes": [asdict(result) for result in results],
    }
