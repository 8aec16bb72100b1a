"""``executive tree``: show the behavior tree a cell compiles to (ascii, dot or png), without running it.

The DOT graph has one node per behaviour: each gets its own id (``n0``, ``n1``, ... in
depth-first order) and its name as the label. Names used as ids would not do: Graphviz reads
``a:b`` as node ``a``, port ``b``, so every ``sweep: ...`` behaviour would merge into one
node ``sweep``. PNG is rendered by Graphviz's ``dot`` program.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

from executive.commands.common import EXIT_BAD_INPUT, EXIT_SUCCESS, Output, claim_outputs, print_problems
from executive.config.loading import ConfigError, load_cell

FORMATS = ("ascii", "dot", "png")
GRAPHVIZ_MISSING = (
    "error: --format png needs Graphviz's 'dot' program, which is not installed: install Graphviz "
    "(`make setup` does, or `apt-get install graphviz`), or use --format dot and render it elsewhere"
)
FONT_SIZE_PT = 9
FORMAT_OF_SUFFIX = {".png": "png", ".dot": "dot", ".gv": "dot"}  # an --out name that says its format


def _out_problem(out: Path | None, format_: str) -> str | None:
    """Why ``--out`` contradicts ``--format`` (one line), or None: a ``.json`` name for a tree
    that has no JSON form, a ``.png``/``.dot`` name of another format, a PNG without ``.png``."""
    if out is None:
        return None
    suffix = out.suffix.lower()
    if suffix == ".json":
        return f"--out {out}: the tree has no JSON form; give a .txt (ascii), .dot or .png path"
    named = FORMAT_OF_SUFFIX.get(suffix)
    if named is not None and named != format_:
        return f"--out {out}: a {suffix} file holds --format {named}, not {format_}"
    if format_ == "png" and suffix != ".png":
        return f"--out {out}: --format png writes a PNG image; give a .png path"
    return None


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "tree", help="show the behavior tree a cell compiles to, without running it"
    )
    parser.add_argument("cell", type=Path, metavar="CELL.yaml")
    parser.add_argument(
        "--format", choices=FORMATS, default="ascii", help="text, Graphviz DOT, or a PNG image"
    )
    parser.add_argument("--heuristic", action="store_true", help="the tree of a --heuristic run")
    parser.add_argument(
        "--out",
        type=Path,
        metavar="PATH",
        help="write it to this file (default: ascii and dot to stdout, png to CELL_ID_tree.png)",
    )
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    try:
        cell = load_cell(args.cell)
    except ConfigError as error:
        print_problems(error)
        return EXIT_BAD_INPUT
    out = args.out
    problem = _out_problem(out, args.format)
    if problem is not None:
        print(f"error: {problem}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if out is None and args.format == "png":
        out = Path(f"{cell.config.cell_id}_tree.png")
    claim = claim_outputs(Output("--out", out))
    if claim is None:
        return EXIT_BAD_INPUT
    with claim:
        return _show(args, cell, out)


def _node_style(behaviour) -> dict[str, str]:
    """py_trees' own look: selectors cyan octagons, sequences orange boxes, parallels gold
    parallelograms, decorators white ellipses, leaves grey ellipses."""
    from py_trees import composites, decorators

    if isinstance(behaviour, composites.Selector):
        shape, colour = "octagon", "cyan"
    elif isinstance(behaviour, composites.Sequence):
        shape, colour = "box", "orange"
    elif isinstance(behaviour, composites.Parallel):
        shape, colour = "parallelogram", "gold"
    elif isinstance(behaviour, decorators.Decorator):
        shape, colour = "ellipse", "ghostwhite"
    else:
        shape, colour = "ellipse", "gray"
    return {"shape": shape, "style": "filled", "fillcolor": colour, "fontsize": str(FONT_SIZE_PT)}


def dot_graph(root):
    """A :class:`pydot.Dot` of the tree under ``root``, drawn left to right: every behaviour
    a node of its own (id ``nK``, label its name), an edge from each parent to each child in
    order.

    Raises:
        ImportError: pydot is not installed.
    """
    import pydot

    # Left to right: a cell's tree is a few levels deep and tens of leaves wide.
    graph = pydot.Dot("behavior_tree", graph_type="digraph", ordering="out", rankdir="LR")
    graph.set_node_defaults(fontname="times-roman")
    ids: dict[int, str] = {}

    def add(behaviour, parent_id: str | None) -> None:
        node_id = f"n{len(ids)}"
        ids[id(behaviour)] = node_id
        graph.add_node(pydot.Node(node_id, label=behaviour.name, **_node_style(behaviour)))
        if parent_id is not None:
            graph.add_edge(pydot.Edge(parent_id, node_id))
        for child in behaviour.children:
            add(child, node_id)

    add(root, None)
    return graph


def _show(args: argparse.Namespace, cell, out: Path | None) -> int:
    import py_trees

    from executive.cell.report import atomic_output, write_bytes_atomically
    from executive.tree.compiler import compile_tree

    root = compile_tree(cell.config, mode="heuristic" if args.heuristic else "planned")
    if args.format == "ascii":
        text = py_trees.display.ascii_tree(root)
    else:
        try:
            graph = dot_graph(root)
        except ImportError:
            print(
                "error: --format dot/png needs the pydot package, which is not installed (make setup)",
                file=sys.stderr,
            )
            return EXIT_BAD_INPUT
        text = graph.to_string()
    if args.format == "png":
        if shutil.which("dot") is None:
            print(GRAPHVIZ_MISSING, file=sys.stderr)
            return EXIT_BAD_INPUT
        with atomic_output(out) as temporary:
            graph.write_png(str(temporary))
        print(f"tree written to {out}")
        return EXIT_SUCCESS
    if out is None:
        print(text, end="" if text.endswith("\n") else "\n")
        return EXIT_SUCCESS
    write_bytes_atomically(out, text.encode("utf-8"))
    print(f"tree written to {out}")
    return EXIT_SUCCESS
