"""The paper's "heuristic" baseline: hand-tuned parameters plus simple geometric rules.

Each primitive's rule and its tuned constants live in the primitive's module
(``Primitive.heuristic_values``: ``skills/sweep.py``, ``push.py``, ``transport.py``). A
person tuned these values on ``shelf_035.yaml`` only (seeds 0-4, by watching runs; the
record is in ``benchmarks/README.md``); the rules adapt them to the perceived scene: where
the free space starts, how long and thick the item is. Here they are clipped into the
cell's bounds narrowed to what the scene allows (:func:`skills.feasibility.scene_space`: the
walls, the free space, the gripper's size), so a heuristic never leaves the space a planner
searches and never starts inside a wall.
"""

from __future__ import annotations

from skills.context import SkillContext
from skills.feasibility import scene_space
from skills.parameter_spaces import ParameterSpace
from skills.registry import primitive


def _clip(space: ParameterSpace, values: dict[str, float]) -> dict[str, float]:
    return {name: min(max(values[name], low), high) for name, low, high in space.bounds}


def heuristic_parameters(skill: str, context: SkillContext, space: ParameterSpace) -> dict[str, float]:
    """Heuristic parameters of ``skill`` for the perceived ``context``, within ``space``
    (the cell's bounds) narrowed to the scene's feasible region.

    Raises:
        KeyError: ``skill`` is not registered.
    """
    return _clip(scene_space(skill, context, space), primitive(skill).heuristic_values(context))
