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


# NB: budgets (docs/rl.md, Budgets), in environment steps, the same on any machine. SAC
# 200,000 control steps (213 episodes of 940), PPO 600,000 (638 episodes), param_ppo 3,000
# primitive executions (at most 1,000 episodes). Measured on this 2-core machine at a load
# of about 8 (other simulator jobs beside it): SAC trained about 25 steps/s, PPO about 62
# steps/s and param_ppo about 0.6 primitives/s, all on 2 processes; at that rate each is
# 1.5-3 hours, and about an hour on an idle machine (at least the hour per low-level method
# and the 2,000 primitive executions the baselines are owed).
METHODS: dict[str, Method] = {
    "sac": Method(
        name="sac",
        algorithm="SAC",
        environment="low_level",
        default_steps=200_000,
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
        default_steps=600_000,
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
        default_steps=3_000,
        checkpoint_every_steps=300,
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
