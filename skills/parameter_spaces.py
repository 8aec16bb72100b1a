"""Parameter spaces of the behavior primitives: names, units and hard limits.

The cell YAML narrows each parameter to bounds inside these hard limits; the optimisers
work on a normalised vector in [-1, 1] mapped onto the cell's bounds. Names carry their
unit (``_m`` metres, ``_deg`` degrees). Frames are those of the paper's parameterisation:

* sweep: ``y_m`` start offset along the shelf width from the shelf centre (shelf frame),
  ``h_m`` sweeping height above the shelf board, ``d_m`` sliding distance along the shelf,
  ``theta_deg`` gripper rotation during the sweep.
* push: ``x_m``, ``y_m`` start position of the push relative to the table item's centre
  (world axes), ``d_m`` push distance towards the table edge.
* transport: ``y_m`` insertion offset along the shelf width from the shelf centre,
  ``h_m`` insertion height of the item's lower end above the board, ``d_m`` sliding
  distance after insertion, ``theta_deg`` gripper rotation during insertion.
"""

from __future__ import annotations

from dataclasses import dataclass

SKILL_NAMES: tuple[str, ...] = ("sweep", "push", "transport")
"""Every primitive, in the only order a skill sequence may use them."""


@dataclass(frozen=True)
class ParameterSpec:
    """One skill parameter.

    Attributes:
        name: Parameter name with its unit suffix, e.g. ``y_m``.
        hard_min: Smallest value any cell may allow (unit of the name).
        hard_max: Largest value any cell may allow (unit of the name).
        meaning: One line for humans.
    """

    name: str
    hard_min: float
    hard_max: float
    meaning: str


PARAMETER_SPECS: dict[str, tuple[ParameterSpec, ...]] = {
    "sweep": (
        ParameterSpec("y_m", -0.20, 0.20, "start offset along the shelf from its centre"),
        ParameterSpec("h_m", 0.0, 0.30, "sweeping height above the shelf board"),
        ParameterSpec("d_m", 0.0, 0.35, "sliding distance along the shelf"),
        ParameterSpec("theta_deg", -90.0, 90.0, "gripper rotation during the sweep"),
    ),
    "push": (
        ParameterSpec("x_m", -0.20, 0.20, "push start x relative to the item centre"),
        ParameterSpec("y_m", -0.30, 0.30, "push start y relative to the item centre"),
        ParameterSpec("d_m", 0.0, 0.25, "push distance towards the table edge"),
    ),
    "transport": (
        ParameterSpec("y_m", -0.20, 0.20, "insertion offset along the shelf from its centre"),
        ParameterSpec("h_m", 0.0, 0.30, "insertion height of the item's lower end above the board"),
        ParameterSpec("d_m", -0.20, 0.20, "sliding distance along the shelf after insertion"),
        ParameterSpec("theta_deg", -90.0, 90.0, "gripper rotation during insertion"),
    ),
}


def parameter_names(skill: str) -> tuple[str, ...]:
    """Returns the ordered parameter names of ``skill``."""
    return tuple(spec.name for spec in PARAMETER_SPECS[skill])
