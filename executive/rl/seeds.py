"""The seed ranges of the RL baselines: training seeds, evaluation seeds, drawn scene seeds.

Training and evaluation never share a scene. A training run's seed (100-199) seeds the
policy, the optimiser and its environments: environment ``rank`` starts on scene seed
``seed + rank``, and every later episode's scene seed is drawn by that environment's own
generator from :data:`DRAWN_SCENE_SEEDS` (which leaves out 0-19). Evaluation runs each
scene seed of 0-19 once (the cell's scene seed, as ``executive run --seed``); a learning-rate
sweep compares its runs on :data:`VALIDATION_SEEDS`, training-range scenes.
"""

from __future__ import annotations

TRAINING_SEEDS = range(100, 200)  # a training run's seed (policy, optimiser, first scenes)
EVALUATION_SEEDS = range(0, 20)  # the scene seeds a policy is scored on
# NB: the scenes a learning-rate sweep picks its rate on (executive.rl.protocol): within the
# training range, so the choice never sees an evaluation scene; the protocol trains on seed 100,
# whose environments start on scenes 100 and 101 and draw the rest from DRAWN_SCENE_SEEDS.
VALIDATION_SEEDS = range(190, 200)
DRAWN_SCENE_SEEDS = range(20, 2**31)  # where an unseeded reset draws its scene seed from


class SeedError(ValueError):
    """A seed outside its range, or a seed list that cannot be read (one line)."""


def describe(seeds: range) -> str:
    """``100-199`` for ``range(100, 200)``."""
    return f"{seeds.start}-{seeds.stop - 1}"


def check_training_seed(seed: int) -> int:
    """Returns ``seed`` if it is a training seed.

    Raises:
        SeedError: It is not within :data:`TRAINING_SEEDS`.
    """
    if seed not in TRAINING_SEEDS:
        raise SeedError(f"training seeds lie in {describe(TRAINING_SEEDS)} (got {seed})")
    return seed


def parse_evaluation_seeds(text: str) -> list[int]:
    """The evaluation seeds of ``0-19``, ``3`` or ``0,2,5-7`` (in the order given, no repeats).

    Raises:
        SeedError: Not a list of whole numbers and ranges, a repeat, or a seed outside
            :data:`EVALUATION_SEEDS`.
    """
    seeds: list[int] = []
    for item in (part.strip() for part in text.split(",")):
        first, separator, last = item.partition("-")
        try:
            low = int(first)
            high = int(last) if separator else low
        except ValueError:
            raise SeedError(f"expected seeds such as 0-19 or 0,3,5 (got {text!r})") from None
        if high < low:
            raise SeedError(f"the range {item} runs backwards")
        for seed in range(low, high + 1):
            if seed not in EVALUATION_SEEDS:
                raise SeedError(f"evaluation seeds lie in {describe(EVALUATION_SEEDS)} (got {seed})")
            if seed in seeds:
                raise SeedError(f"seed {seed} is given twice")
            seeds.append(seed)
    return seeds
