"""The registry of behavior primitives: one home per skill.

Everything the executive knows about a skill comes from its :class:`~skills.primitive.Primitive`
subclass (its own module) through this registry: cell files, demonstrations and the command
line accept exactly the registered names, and a cell's skills must keep the registration
order. A new primitive is one new module plus one :func:`register` line below (or a
:func:`register` call before the cell is loaded).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from skills.parameter_spaces import ParameterSpec
from skills.primitive import ITEM_GOALS, Primitive
from skills.push import Push
from skills.sweep import Sweep
from skills.transport import Transport

_PRIMITIVES: dict[str, Primitive] = {}


def register(primitive: Primitive) -> Primitive:
    """Adds ``primitive`` after the registered ones (its place in a cell's skill order).

    Raises:
        ValueError: Its name is taken, or a declaration is inconsistent (a parameter named
            twice, a hard minimum above its maximum, an unknown ``item_goal``, or a
            collection prerequisite that is not registered before it).
    """
    name = primitive.name
    if name in _PRIMITIVES:
        raise ValueError(f"a primitive named {name!r} is already registered")
    names = [spec.name for spec in primitive.parameters]
    if len(set(names)) != len(names):
        raise ValueError(f"{name}: a parameter is named twice ({names})")
    for spec in primitive.parameters:
        if spec.hard_min > spec.hard_max:
            raise ValueError(f"{name}: {spec.name} has hard_min {spec.hard_min} > hard_max {spec.hard_max}")
    if primitive.item_goal not in ITEM_GOALS:
        raise ValueError(f"{name}: item_goal {primitive.item_goal!r} is not one of {', '.join(ITEM_GOALS)}")
    unknown = [skill for skill in primitive.collection_prerequisites if skill not in _PRIMITIVES]
    if unknown:
        raise ValueError(f"{name}: collection prerequisites {unknown} are not registered before it")
    _PRIMITIVES[name] = primitive
    return primitive


def unregister(name: str) -> Primitive:
    """Removes a registered primitive (for tests that register a toy one); returns it.

    Raises:
        KeyError: No primitive of that name (the message names the known skills).
    """
    found = primitive(name)
    del _PRIMITIVES[name]
    return found


@contextmanager
def registered(extra: Primitive) -> Iterator[Primitive]:
    """Registers ``extra`` for the duration of a ``with`` block (tests)."""
    register(extra)
    try:
        yield extra
    finally:
        _PRIMITIVES.pop(extra.name, None)


def primitive(name: str) -> Primitive:
    """The registered primitive called ``name``.

    Raises:
        KeyError: Not registered (the message names the known skills).
    """
    try:
        return _PRIMITIVES[name]
    except KeyError:
        raise KeyError(f"unknown skill {name!r} (known skills: {', '.join(_PRIMITIVES)})") from None


def skill_names() -> tuple[str, ...]:
    """The registered skills in registration order, the only order a cell's skills may use."""
    return tuple(_PRIMITIVES)


def parameter_specs(name: str) -> tuple[ParameterSpec, ...]:
    """The parameters of skill ``name`` in canonical order, with their hard limits."""
    return primitive(name).parameters


register(Sweep())
register(Push())
register(Transport())
