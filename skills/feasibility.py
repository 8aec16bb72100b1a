"""Where a primitive's parameters are feasible in the perceived scene.

A cell file's bounds are fixed per cell: ``y_m`` in [-0.17, 0.17] fits a 0.35 m shelf, but
in a 0.18 m shelf most of that range lies beyond the walls. Each primitive therefore states
the scene's own limits on its parameters (:meth:`skills.primitive.Primitive.scene_limits`:
the walls, the free space beside the objects and the gripper's size, from the decision's
:class:`~skills.context.SkillContext`), and :func:`scene_space` intersects them with the
cell's bounds, which remain the outer limits. The heuristic is clipped into that space and
every optimiser samples only inside it, so no candidate starts inside a wall.

Lifecycle: one space per decision (per perceived scene), computed where the decision's
context is: :func:`skills.heuristics.heuristic_parameters` and the planning problem
(``executive/cell/planning.py``). Execution still validates parameters against the cell's
bounds only (a person's ``--params`` may go anywhere the cell allows).
"""

from __future__ import annotations

from skills.context import SkillContext
from skills.parameter_spaces import ParameterSpace
from skills.registry import primitive


def feasible_interval(low_m: float, high_m: float, outer: tuple[float, float]) -> tuple[float, float]:
    """The interval [low, high] of a scene limit, intersected with ``outer`` (a cell's bounds).

    An empty scene interval (``low > high``: no value fits, e.g. a free space narrower than
    the gripper needs) becomes its midpoint, the value that violates both sides least; a
    scene interval wholly outside ``outer`` becomes the bound of ``outer`` nearest to it.
    Either way the result is a single value (low == high), never empty.
    """
    if low_m > high_m:
        low_m = high_m = (low_m + high_m) / 2
    lo, hi = max(low_m, outer[0]), min(high_m, outer[1])
    if lo > hi:  # no overlap: the outer bound on the scene interval's side
        value = outer[1] if high_m > outer[1] else outer[0]
        return value, value
    return lo, hi


def scene_space(skill: str, context: SkillContext, space: ParameterSpace) -> ParameterSpace:
    """``space`` (the cell's bounds of ``skill``) narrowed to what ``context``'s scene allows.

    Parameters the primitive does not limit keep their bounds. The result's bounds may be
    a single value (see :func:`feasible_interval`).
    """
    limits = primitive(skill).scene_limits(context)
    if not limits:
        return space
    bounds = []
    for name, low, high in space.bounds:
        if name in limits:
            low, high = feasible_interval(*limits[name], (low, high))
        bounds.append((name, float(low), float(high)))
    return ParameterSpace(skill=space.skill, bounds=tuple(bounds))
