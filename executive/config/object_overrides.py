"""A cell with its objects replaced: what a stow order says is on the table and in the bin.

A cell file draws its objects from ranges (random boxes) or names catalog objects; a
warehouse order instead knows the exact item and, sometimes, the bin's contents.
:func:`cell_with_objects` returns a copy of a loaded cell whose ``table_item`` (and,
when given, ``shelf_objects.objects``) are those exact objects, re-validated by the same
schema and catalog rules as a cell file, so the simulator spawns them through its one
ordinary path (:mod:`executive.backends.sim.scene_sampling` draws a box whose range is a
single value as exactly that box).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from pydantic import ValidationError

from executive.config.loading import (
    ConfigError,
    LoadedCell,
    _fallback_problems,
    _format_validation_error,
    catalog_problems,
    parse_data,
)
from executive.config.schema import CellConfig, ObjectChoice


@dataclass(frozen=True)
class ExactBox:
    """A box of known size and mass, as a warehouse's inventory knows it.

    Attributes:
        size_m: Full extent along the cell object's own x, y, z, m.
        mass_kg: Mass, kg (uniform density).
    """

    size_m: tuple[float, float, float]
    mass_kg: float

    def choice(self) -> ObjectChoice:
        """The cell-file object of exactly this box (a random box whose ranges are one value)."""
        volume_m3 = self.size_m[0] * self.size_m[1] * self.size_m[2]
        density_kg_m3 = self.mass_kg / volume_m3
        return parse_data(
            ObjectChoice,
            {
                "random_box": {
                    "size_m": {"min": list(self.size_m), "max": list(self.size_m)},
                    "density_kg_m3": {"min": density_kg_m3, "max": density_kg_m3},
                }
            },
        )


@dataclass(frozen=True)
class ExactObjects:
    """What a cell was given in place of its own objects (:attr:`LoadedCell.exact_objects`),
    so a backend whose simulator is elsewhere (a zenoh driver) can spawn them too.

    Attributes:
        item: The table item.
        shelf_objects: The shelf's objects (2-4), or None: the cell's own.
    """

    item: ExactBox
    shelf_objects: tuple[ExactBox, ...] | None = None


def cell_with_objects(
    cell: LoadedCell, *, item: ExactBox, shelf_objects: Sequence[ExactBox] | None = None
) -> LoadedCell:
    """A copy of ``cell`` whose table item is ``item`` and, when given, whose shelf objects
    are ``shelf_objects`` (2-4 of them, nearest the lean wall first).

    Args:
        cell: A validated cell.
        item: The item lying on the table (x across, y along the table edge's normal, z up).
        shelf_objects: The bin's contents standing in the shelf (x into the shelf, y across
            it, z up); None keeps the cell's own.

    Returns:
        The copy, with the same path and catalog (relative paths resolve as before), and the
        objects given as its ``exact_objects``.

    Raises:
        ConfigError: The objects break a rule of the cell file (e.g. they leave no free slot),
            one line per problem naming the field.
    """
    data = cell.config.model_dump(mode="json")
    try:
        # NB: inside the try: a box the object schema refuses (e.g. its density) is a
        # ConfigError too (a driver validates boxes from the wire with this function)
        data["table_item"]["object"] = item.choice().model_dump(mode="json", exclude_none=True)
        if shelf_objects is not None:
            data["shelf_objects"]["objects"] = [
                box.choice().model_dump(mode="json", exclude_none=True) for box in shelf_objects
            ]
        config = parse_data(CellConfig, data)
    except ValidationError as error:
        raise ConfigError(cell.path, _format_validation_error(error)) from None
    problems = _fallback_problems(config) + catalog_problems(config, cell.catalog)
    if problems:
        raise ConfigError(cell.path, problems)
    exact = ExactObjects(item, None if shelf_objects is None else tuple(shelf_objects))
    return LoadedCell(config=config, catalog=cell.catalog, path=cell.path, exact_objects=exact)
