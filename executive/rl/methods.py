"""The RL baselines of Table 2: which algorithm on which environment, budgets and settings.

Pure data (no gymnasium or stable-baselines3 import), so the ``executive rl`` verb can list
the methods without the ``rl`` extra. :mod:`executive.rl.training` builds them.

- ``sac``: Soft Actor-Critic on the low-level environment (end-effector deltas).
- ``ppo``: PPO on the low-level environment.
- ``param_ppo``: PPO on the primitive-level environment (actions: the primitives'
  normalised parameters), the paper's parameterised PPO.

Every method trains with the same care: observations and rewards normalised by running
statistics (stable-baselines3's ``VecNormalize``; the environments' own rewards stay the
paper's), the library's default network sizes for its algorithm family, and a sweep of the
learning rate (:data:`LEARNING_RATE_SWEEP`) at a quarter budget before the full run.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

EnvironmentKind = Literal["low_level", "primitive"]


@dataclass(frozen=True)
class Method:
    """One baseline.

    Attributes:
        name: The ``--method`` name.
        algorithm: ``SAC`` or ``PPO`` (stable-baselines3's class).
        environment: ``low_level`` or ``primitive``.
        default_steps: The budget ``executive rl train`` runs without ``--steps``, in
            environment steps (control steps, or primitive executions).
        checkpoint_every_steps: Environment steps between two saved checkpoints.
        learning_rate: The default learning rate (constant).
        hyperparameters: The algorithm's other settings (stable-baselines3 keyword arguments;
            PPO's ``n_steps`` is per environment).
    """

    name: str
    algorithm: Literal["SAC", "PPO"]
    environment: EnvironmentKind
    default_steps: int
    checkpoint_every_steps: int
    learning_rate: float
    hyperparameters: dict[str, Any] = field(default_factory=dict)


# NB: budgets (docs/rl.md, Budgets), in environment steps, the same on any machine: SAC
# 100,000 control steps (106 episodes of 940), PPO 200,000 (213 episodes), param_ppo 2,000
# primitive executions (at most 667 episodes of 3; PPO rounds up to whole updates, 2,016 with
# 2 environments). Each is at least an hour of CPU on this 2-core machine (measured on 2
# processes: SAC 0.041, PPO 0.021 CPU seconds per control step; param_ppo about 2.4 CPU
# seconds per primitive), and the three with their learning-rate sweeps fit one working day.
METHODS: dict[str, Method] = {
    "sac": Method(
        name="sac",
        algorithm="SAC",
        environment="low_level",
        default_steps=100_000,
        checkpoint_every_steps=25_000,
        learning_rate=3e-4,
        hyperparameters={
            "batch_size": 256,
            "gamma": 0.99,
            "tau": 0.005,
            "learning_starts": 1_000,
            "train_freq": 1,
            "policy_kwargs": {"net_arch": [256, 256]},
        },
    ),
    "ppo": Method(
        name="ppo",
        algorithm="PPO",
        environment="low_level",
        default_steps=200_000,
        checkpoint_every_steps=50_000,
        learning_rate=3e-4,
        hyperparameters={
            "n_steps": 1024,
            "batch_size": 64,
            "n_epochs": 10,
            "gamma": 0.99,
            "gae_lambda": 0.95,
            "clip_range": 0.2,
            "ent_coef": 0.0,
            "policy_kwargs": {"net_arch": [64, 64]},
        },
    ),
    "param_ppo": Method(
        name="param_ppo",
        algorithm="PPO",
        environment="primitive",
        default_steps=2_000,
        checkpoint_every_steps=288,
        learning_rate=3e-4,
        hyperparameters={
            "n_steps": 48,
            "batch_size": 48,
            "n_epochs": 10,
            "gamma": 0.99,
            "gae_lambda": 0.95,
            "clip_range": 0.2,
            "ent_coef": 0.0,
            "policy_kwargs": {"net_arch": [64, 64]},
        },
    ),
}
METHOD_NAMES = tuple(METHODS)
LEARNING_RATE_SWEEP = (1e-4, 3e-4, 1e-3)  # at a quarter budget; then the best at the full one
