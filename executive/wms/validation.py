"""An order against the cell and the robot's limits: typed errors, and the cell it runs in.

The checks, each an :class:`~executive.wms.messages.ErrorEntry` naming the field:
``destination.bin_id`` is the cell's id; the item is a box with ``length_m >= width_m >=
thickness_m``; its mass is at most ``robot.max_payload_kg``; its thickness lies within
``robot.item_thickness_m`` and the gripper's opening (the side grasp closes across it);
stood up in the bin it fits under ``shelf.inner_height_m`` and within ``shelf.depth_m``; and
beside the bin's contents (the order's, else the cell's at their thickest) it leaves
``shelf_objects.min_free_slot_m`` free. Finally the cell with the order's objects
(:func:`executive.config.object_overrides.cell_with_objects`) must pass the cell file's own
rules.

How an order's boxes map to the cell's objects: the item lies flat on the table with its
length along the cell item's y, its width along x and its thickness up (z); the contents
stand in the bin with their width into the shelf (x), their thickness across it (y) and
their length up (z).
"""

from __future__ import annotations

from executive.config.loading import ConfigError, LoadedCell, _object_extent_range
from executive.config.object_overrides import ExactBox, cell_with_objects
from executive.wms.messages import ErrorEntry, Order, Sku


def item_box(item: Sku) -> ExactBox:
    """The order's item as the cell's table item (flat: width x, length y, thickness z)."""
    return ExactBox((item.width_m, item.length_m, item.thickness_m), item.mass_kg)


def content_box(content: Sku) -> ExactBox:
    """One of the bin's contents as a shelf object (upright: width x, thickness y, length z)."""
    return ExactBox((content.width_m, content.thickness_m, content.length_m), content.mass_kg)


def _dimension_problems(sku: Sku, where: str) -> list[ErrorEntry]:
    if sku.length_m >= sku.width_m >= sku.thickness_m:
        return []
    return [
        ErrorEntry(
            error_type="inconsistent_dimensions",
            field=where,
            description=(
                f"expected length_m >= width_m >= thickness_m (got {sku.length_m}, {sku.width_m}, "
                f"{sku.thickness_m} m)"
            ),
            hint="give the longest side as length_m and the shortest as thickness_m",
        )
    ]


def order_problems(order: Order, cell: LoadedCell) -> list[ErrorEntry]:
    """Why ``cell`` cannot take ``order`` (empty: it can). See the module docstring."""
    config = cell.config
    robot, shelf = config.robot, config.shelf
    if order.destination.bin_id != config.cell_id:
        return [
            ErrorEntry(
                error_type="unknown_destination",
                field="destination.bin_id",
                description=f"this cell serves the bin {config.cell_id!r} (got {order.destination.bin_id!r})",
            )
        ]
    item = order.item
    problems = _dimension_problems(item, "item")
    for index, content in enumerate(order.bin_contents or []):
        problems += _dimension_problems(content, f"bin_contents.{index}")
    if item.mass_kg > robot.max_payload_kg:
        problems.append(
            ErrorEntry(
                error_type="too_heavy",
                field="item.mass_kg",
                description=f"{item.mass_kg} kg is above the arm's payload limit of {robot.max_payload_kg} kg",
            )
        )
    limits = robot.item_thickness_m
    if item.thickness_m > robot.gripper_opening_m:
        problems.append(
            ErrorEntry(
                error_type="too_large_for_gripper",
                field="item.thickness_m",
                description=(
                    f"{item.thickness_m} m is wider than the gripper opens ({robot.gripper_opening_m} m)"
                ),
            )
        )
    elif not limits.min <= item.thickness_m <= limits.max:
        problems.append(
            ErrorEntry(
                error_type="thickness_out_of_range",
                field="item.thickness_m",
                description=(
                    f"{item.thickness_m} m is outside the {limits.min}-{limits.max} m the grasp holds"
                ),
            )
        )
    if item.length_m > shelf.inner_height_m:
        problems.append(
            ErrorEntry(
                error_type="no_free_space",
                field="item.length_m",
                description=f"{item.length_m} m stood up is taller than the bin ({shelf.inner_height_m} m)",
            )
        )
    if item.width_m > shelf.depth_m:
        problems.append(
            ErrorEntry(
                error_type="no_free_space",
                field="item.width_m",
                description=f"{item.width_m} m is deeper than the bin ({shelf.depth_m} m)",
            )
        )
    if order.bin_contents is not None:
        contents_m = sum(content.thickness_m for content in order.bin_contents)
        where = "bin_contents"
    else:
        contents_m = sum(
            _object_extent_range(choice, cell.catalog)[1][1] for choice in config.shelf_objects.objects
        )
        where = "item.thickness_m"
    needed_m = contents_m + item.thickness_m + config.shelf_objects.min_free_slot_m
    if needed_m > shelf.width_m + 1e-9:
        problems.append(
            ErrorEntry(
                error_type="no_free_space",
                field=where,
                description=(
                    f"the contents ({contents_m:.3f} m) and the item ({item.thickness_m} m) with the free slot "
                    f"({config.shelf_objects.min_free_slot_m} m) are wider than the bin ({shelf.width_m} m)"
                ),
            )
        )
    if problems:
        return problems
    try:
        cell_for_order(order, cell)
    except ConfigError as error:
        return [
            ErrorEntry(error_type="no_free_space", field="bin_contents", description=line)
            for line in error.problems
        ]
    return []


def cell_for_order(order: Order, cell: LoadedCell) -> LoadedCell:
    """``cell`` with the order's item on the table and its contents (if given) in the bin.

    Raises:
        ConfigError: The objects break a rule of the cell file.
    """
    contents = None if order.bin_contents is None else [content_box(c) for c in order.bin_contents]
    return cell_with_objects(cell, item=item_box(order.item), shelf_objects=contents)
