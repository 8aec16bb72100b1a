"""``executive validate``: check cell files and print a summary of each valid one."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from executive.commands.common import EXIT_BAD_INPUT, EXIT_SUCCESS, print_problems
from executive.config.loading import ConfigError, LoadedCell, load_cell


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("validate", help="check cell files and summarise them")
    parser.add_argument("cells", nargs="+", type=Path, metavar="CELL.yaml")
    parser.set_defaults(handler=run)


def _describe_object(cell: LoadedCell, choice: Any) -> str:
    return choice.catalog if choice.catalog is not None else "random_box"


def summarise(cell: LoadedCell) -> str:
    """A short human summary of a valid cell."""
    config = cell.config
    backend = config.backend
    backend_text = (
        f"sim ({backend.control_rate_hz:g} Hz)"
        if backend.kind == "sim"
        else f"zenoh {backend.endpoints} {backend.key_prefix}"
    )
    shelf = config.shelf
    objects = ", ".join(_describe_object(cell, choice) for choice in config.shelf_objects.objects)
    tilt = config.shelf_objects.tilt_deg
    cameras = ", ".join(f"{c.name} {c.resolution_px[0]}x{c.resolution_px[1]}" for c in config.cameras)
    lines = [
        f"{config.cell_id}: valid ({cell.path})",
        f"  backend     {backend_text}",
        f"  shelf       {shelf.width_m:g} m wide, {shelf.depth_m:g} m deep, walls {shelf.wall_height_m:g} m",
        f"  on shelf    {len(config.shelf_objects.objects)} objects: {objects}; tilt {tilt.min:g}-{tilt.max:g} deg",
        f"  to stow     {_describe_object(cell, config.table_item.object)}",
        f"  skills      {' -> '.join(step.skill for step in config.skills)}",
        f"  cameras     {cameras}",
        f"  success     tilt <= {config.success.max_tilt_deg:g} deg, in shelf within {config.success.in_shelf_margin_m:g} m",
        f"  planner     {config.planner.optimizer}, {config.planner.samples} samples, prior {config.planner.prior}, "
        f"trust margin {config.planner.trust_margin}, model {config.model.kind}"
        f"{' (compiled)' if config.model.compile else ''}"
        f"{f', second opinion {config.model.second_opinion}' if config.model.second_opinion else ''}"
        f"{f', {config.planner.workers} rollout workers' if config.planner.workers else ''}",
        f"  perception  {config.perception.source}; seed {config.seed}",
    ]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    status = EXIT_SUCCESS
    for path in args.cells:
        try:
            cell = load_cell(path)
        except ConfigError as error:
            print_problems(error)
            status = EXIT_BAD_INPUT
            continue
        print(summarise(cell))
    return status
