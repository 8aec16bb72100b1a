"""Parameter spaces of the behavior primitives: names, units and hard limits.

Each primitive declares its parameters (:class:`ParameterSpec`: name, hard limits, meaning)
in its own module (``Primitive.parameters``; :func:`skills.registry.parameter_specs`). The
cell YAML narrows each parameter to bounds inside these hard limits; the optimisers work on
a normalised vector in [-1, 1] mapped onto the cell's bounds. Names carry their unit
(``_m`` metres, ``_deg`` degrees); what each one means, in which frame, is in its
primitive's module docstring (``skills/sweep.py``, ...).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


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


def parameter_names(skill: str) -> tuple[str, ...]:
    """Returns the ordered parameter names of ``skill``."""
    from skills.registry import parameter_specs  # the registry imports the primitives, which import this

    return tuple(spec.name for spec in parameter_specs(skill))


class ParameterError(ValueError):
    """Skill parameters that cannot be used (unknown name, missing, NaN, out of bounds)."""


@dataclass(frozen=True)
class ParameterSpace:
    """A skill's parameters within one cell's bounds.

    Attributes:
        skill: A registered skill's name (:mod:`skills.registry`).
        bounds: Parameter name -> (min, max) in the name's unit, in canonical order.
    """

    skill: str
    bounds: tuple[tuple[str, float, float], ...]

    @classmethod
    def from_bounds(cls, skill: str, bounds: dict[str, tuple[float, float]]) -> ParameterSpace:
        """The space of ``skill`` with the cell's bounds (checked by the cell schema)."""
        return cls(
            skill=skill, bounds=tuple((name, *map(float, bounds[name])) for name in parameter_names(skill))
        )

    @property
    def names(self) -> tuple[str, ...]:
        """Parameter names in canonical order."""
        return tuple(name for name, _, _ in self.bounds)

    def low_high(self, dtype=None):
        """(low, high) tensors of shape (P,)."""
        import torch

        dtype = dtype or torch.float64
        return (
            torch.tensor([low for _, low, _ in self.bounds], dtype=dtype),
            torch.tensor([high for _, _, high in self.bounds], dtype=dtype),
        )

    def to_physical(self, normalised):
        """Maps normalised parameters (..., P) in [-1, 1] onto the bounds (differentiable)."""
        low, high = self.low_high(normalised.dtype)
        return low + (normalised.clamp(-1.0, 1.0) + 1.0) * 0.5 * (high - low)

    def to_normalised(self, physical):
        """Inverse of :meth:`to_physical` for parameters (..., P) within bounds."""
        low, high = self.low_high(physical.dtype)
        span = (high - low).clamp_min(1e-12)
        return (physical - low) / span * 2.0 - 1.0

    def validate(self, values: dict[str, float]) -> dict[str, float]:
        """Checks a complete set of physical parameters; returns them in canonical order.

        Raises:
            ParameterError: One line naming the first problem.
        """
        unknown = sorted(set(values) - set(self.names))
        if unknown:
            raise ParameterError(f"{self.skill}: unknown parameter(s) {unknown}; expected {list(self.names)}")
        missing = [name for name in self.names if name not in values]
        if missing:
            raise ParameterError(f"{self.skill}: missing parameter(s) {missing}; expected {list(self.names)}")
        checked = {}
        for name, low, high in self.bounds:
            value = values[name]
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or math.isnan(value)
                or math.isinf(value)
            ):
                raise ParameterError(f"{self.skill}: {name} must be a finite number (got {value!r})")
            if not low <= value <= high:
                raise ParameterError(
                    f"{self.skill}: {name}={value:g} outside the cell's bounds [{low:g}, {high:g}]"
                )
            checked[name] = float(value)
        return checked

    def parse(self, text: str) -> dict[str, float]:
        """Parses ``name=value,name=value`` (the CLI's ``--params``) and validates it."""
        values: dict[str, float] = {}
        for item in (part.strip() for part in text.split(",")):
            if not item:
                continue
            name, separator, raw = item.partition("=")
            name = name.strip()
            if not separator:
                raise ParameterError(f"{self.skill}: expected name=value, got {item!r}")
            if name in values:
                raise ParameterError(f"{self.skill}: {name} given twice")
            try:
                values[name] = float(raw)
            except ValueError:
                raise ParameterError(f"{self.skill}: {name} must be a number (got {raw.strip()!r})") from None
        return self.validate(values)
