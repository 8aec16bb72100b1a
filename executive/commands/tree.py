"""``executive tree``: show the behavior tree a cell compiles to (ascii, dot or png), without running it."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from executive.commands.common import EXIT_BAD_INPUT, EXIT_SUCCESS, Output, claim_outputs, print_problems
from executive.config.loading import ConfigError, load_cell


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "tree", help="show the behavior tree a cell compiles to, without running it"
    )
    parser.add_argument("cell", type=Path, metavar="CELL.yaml")
    parser.add_argument("--format", choices=["ascii", "dot", "png"], default="ascii")
    parser.add_argument("--heuristic", action="store_true", help="the tree of a --heuristic run")
    parser.add_argument("--out", type=Path, help="png file (default: CELL_ID_tree.png)")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    try:
        cell = load_cell(args.cell)
    except ConfigError as error:
        print_problems(error)
        return EXIT_BAD_INPUT
    out = None
    if args.format == "png":  # only a png is written
        out = args.out or Path(f"{cell.config.cell_id}_tree.png")
    claim = claim_outputs(Output("--out", out))
    if claim is None:
        return EXIT_BAD_INPUT
    with claim:
        return _show(args, cell, out)


def _show(args: argparse.Namespace, cell, out: Path | None) -> int:
    import shutil

    import py_trees

    from executive.tree.compiler import compile_tree

    root = compile_tree(cell.config, mode="heuristic" if args.heuristic else "planned")
    if args.format == "ascii":
        print(py_trees.display.ascii_tree(root), end="")
        return EXIT_SUCCESS
    try:
        import pydot  # noqa: F401 - py_trees' dot export needs it
    except ImportError:
        print("error: --format dot/png needs the pydot package, which is not installed", file=sys.stderr)
        return EXIT_BAD_INPUT
    graph = py_trees.display.dot_tree(root)
    if args.format == "dot":
        print(graph.to_string(), end="")
        return EXIT_SUCCESS
    if shutil.which("dot") is None:
        print(
            "error: --format png needs Graphviz's 'dot' program on PATH (not found); "
            "use --format dot and render it elsewhere",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    from executive.cell.report import atomic_output

    with atomic_output(out) as temporary:
        graph.write_png(str(temporary))
    print(f"tree written to {out}")
    return EXIT_SUCCESS
