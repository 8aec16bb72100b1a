"""``executive schema``: the JSON Schema of cell files, for editors and other tools.

The schema is pydantic's of :class:`executive.config.schema.CellConfig` (the model every
cell file is validated against), with ``$schema`` (JSON Schema draft 2020-12) and a
``title``. An editor with the YAML language server completes and checks cell files against
it, e.g. with ``# yaml-language-server: $schema=cell.schema.json`` as a file's first line.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from executive.commands.common import EXIT_BAD_INPUT, EXIT_SUCCESS, Output, claim_outputs

JSON_SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"  # the dialect pydantic writes
TITLE = "executive cell file"


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("schema", help="print the JSON Schema of cell files (editor completion)")
    parser.add_argument("--out", type=Path, metavar="PATH", help="write it to this file instead of stdout")
    parser.set_defaults(handler=run)


def cell_file_schema() -> dict[str, Any]:
    """The JSON Schema of a cell file: ``$schema`` and ``title`` first, then pydantic's
    ``CellConfig.model_json_schema()`` (its ``title``, the model's name, replaced)."""
    from executive.config.schema import CellConfig

    generated = CellConfig.model_json_schema()
    generated.pop("title", None)
    return {"$schema": JSON_SCHEMA_DIALECT, "title": TITLE, **generated}


def run(args: argparse.Namespace) -> int:
    text = json.dumps(cell_file_schema(), indent=2) + "\n"
    if args.out is None:
        print(text, end="")
        return EXIT_SUCCESS
    claim = claim_outputs(Output("--out", args.out))
    if claim is None:
        return EXIT_BAD_INPUT
    from executive.cell.report import write_bytes_atomically

    with claim:
        write_bytes_atomically(args.out, text.encode("utf-8"))
    print(f"schema written to {args.out}")
    return EXIT_SUCCESS
