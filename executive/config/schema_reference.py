"""The cell-file reference (``docs/cell-schema.md``), generated from the schema itself.

The text comes from two places: :meth:`CellConfig.model_json_schema` gives every section's
keys, types, bounds and defaults, and the source of :mod:`executive.config.schema` gives
each model's docstring and each field's comment (the comment on the field's lines plus the
comment block directly above it). So the reference cannot drift from the schema: a test
(``tests/unit/test_schema_reference.py``) fails when the committed file differs from what
this module writes.

Regenerate with ``.venv/bin/python -m executive.config.schema_reference`` (writes
``docs/cell-schema.md``; ``--out PATH`` writes elsewhere, ``--out -`` to stdout).
"""

from __future__ import annotations

import argparse
import ast
import io
import json
import re
import sys
import tokenize
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from executive.config import schema

REPOSITORY_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_OUTPUT = REPOSITORY_ROOT / "docs" / "cell-schema.md"
REGENERATE_COMMAND = ".venv/bin/python -m executive.config.schema_reference"

# The JSON Schema's own name for the file's top level is the root model's title.
ROOT_MODEL = schema.CellConfig


def field_comments(source: str) -> dict[tuple[str, str], str]:
    """Each class field's comment in a module's source.

    Args:
        source: Python source holding class bodies with annotated fields.

    Returns:
        ``{(class name, field name): comment}``: the comment block directly above the
        field (no blank line between) followed by the comments on the field's own lines,
        joined into one line, without the ``#``.
    """
    comments: dict[int, str] = {}
    comment_only_lines: set[int] = set()
    lines = source.splitlines()
    for token in tokenize.generate_tokens(io.StringIO(source).readline):
        if token.type == tokenize.COMMENT:
            line_number = token.start[0]
            comments[line_number] = token.string.lstrip("#").strip()
            if lines[line_number - 1].lstrip().startswith("#"):
                comment_only_lines.add(line_number)
    found: dict[tuple[str, str], str] = {}
    for node in ast.walk(ast.parse(source)):
        if not isinstance(node, ast.ClassDef):
            continue
        for statement in node.body:
            if not (isinstance(statement, ast.AnnAssign) and isinstance(statement.target, ast.Name)):
                continue
            above: list[str] = []
            line_number = statement.lineno - 1
            while line_number in comment_only_lines:
                above.insert(0, comments[line_number])
                line_number -= 1
            own = [
                comments[number]
                for number in range(statement.lineno, (statement.end_lineno or statement.lineno) + 1)
                if number in comments
            ]
            text = " ".join(part for part in above + own if part)
            if text:
                found[(node.name, statement.target.id)] = text
    return found


def _markdown(text: str) -> str:
    """reST-flavoured docstring or comment text as markdown inline text."""
    text = re.sub(r":(?:class|func|meth|mod|attr):`~?([^`]+)`", r"`\1`", text)
    return text.replace("``", "`")


def _cell(text: str) -> str:
    """Text safe inside a markdown table cell."""
    return " ".join(text.split()).replace("|", "\\|")


def _number(value: Any) -> str:
    if isinstance(value, float) and value.is_integer() and abs(value) < 1e15:
        return str(int(value)) if abs(value) >= 1e6 else repr(value)
    return json.dumps(value)


def _bounds(node: dict[str, Any]) -> str:
    """A number's bounds as an interval, e.g. ``(0, 120]``; empty when unbounded."""
    low = "[" if "minimum" in node else "(" if "exclusiveMinimum" in node else None
    high = "]" if "maximum" in node else ")" if "exclusiveMaximum" in node else None
    low_value = node.get("minimum", node.get("exclusiveMinimum"))
    high_value = node.get("maximum", node.get("exclusiveMaximum"))
    if low and high:
        return f"{low}{_number(low_value)}, {_number(high_value)}{high}"
    if low:
        return f"{'>=' if low == '[' else '>'} {_number(low_value)}"
    if high:
        return f"{'<=' if high == ']' else '<'} {_number(high_value)}"
    return ""


def _reference_name(node: dict[str, Any]) -> str | None:
    reference = node.get("$ref")
    return reference.rsplit("/", 1)[1] if reference else None


def _type_text(node: dict[str, Any]) -> str:
    """A JSON Schema node as a short type, with links to the sections of its models."""
    name = _reference_name(node)
    if name is not None:
        return f"[{name}](#{name.lower()})"
    for combinator in ("oneOf", "anyOf"):
        if combinator in node:
            options = [option for option in node[combinator] if option.get("type") != "null"]
            text = " or ".join(_type_text(option) for option in options)
            if len(options) < len(node[combinator]):
                text += " or null"
            return text
    if "const" in node:
        return f"`{json.dumps(node['const'])}`"
    if "enum" in node:
        return "one of " + ", ".join(f"`{json.dumps(value)}`" for value in node["enum"])
    kind = node.get("type")
    if kind == "array":
        if "prefixItems" in node:
            return "[" + ", ".join(_type_text(item) for item in node["prefixItems"]) + "]"
        text = f"list of {_type_text(node.get('items', {}))}"
        if "minItems" in node:
            text += f", at least {node['minItems']}"
        return text
    if kind == "object":
        values = node.get("additionalProperties")
        return f"map of text to {_type_text(values)}" if isinstance(values, dict) else "map"
    if kind in ("number", "integer"):
        bounds = _bounds(node)
        return f"{kind} {bounds}" if bounds else kind
    if kind == "string":
        return f"text matching `{node['pattern']}`" if "pattern" in node else "text"
    if kind == "boolean":
        return "true or false"
    if kind == "null":
        return "null"
    return "any"


def _default_text(node: dict[str, Any], required: bool) -> str:
    if required:
        return "required"
    if "default" not in node:
        return ""
    default = node["default"]
    if isinstance(default, dict) and default and _nested_models(node):
        if "kind" in default:
            return f"`kind: {default['kind']}`, its keys' defaults"
        return "its keys' defaults"
    return f"`{json.dumps(default)}`"


def _nested_models(node: dict[str, Any]) -> list[str]:
    """The model names a field's schema refers to, in order."""
    found: list[str] = []

    def visit(part: Any) -> None:
        if isinstance(part, dict):
            name = _reference_name(part)
            if name is not None and name not in found:
                found.append(name)
            for key, value in part.items():
                if key != "default":
                    visit(value)
        elif isinstance(part, list):
            for value in part:
                visit(value)

    visit(node)
    return found


def _model_order(json_schema: dict[str, Any]) -> tuple[list[str], dict[str, list[str]]]:
    """Models breadth first from the root, and the YAML key paths at which each appears."""
    definitions = json_schema.get("$defs", {})
    root = json_schema["title"]
    order = [root]
    paths: dict[str, list[str]] = {root: [""]}
    index = 0
    while index < len(order):
        name = order[index]
        model = json_schema if name == root else definitions[name]
        for key, node in model.get("properties", {}).items():
            for nested in _nested_models(node):
                is_list = node.get("type") == "array" and nested in _nested_models(node.get("items", {}))
                for prefix in paths[name]:
                    path = f"{prefix}.{key}" if prefix else key
                    paths.setdefault(nested, []).append(path + ("[]" if is_list else ""))
                if nested not in order:
                    order.append(nested)
        index += 1
    return order, paths


def _model_class(name: str) -> type:
    model = getattr(schema, name, None)
    if model is None:
        raise LookupError(f"the schema names a model {name!r} that executive.config.schema does not define")
    return model


def _comment(model: type, field: str, comments: dict[tuple[str, str], str]) -> str:
    # A field inherited from a base model carries the base's comment.
    for klass in model.__mro__:
        if (klass.__name__, field) in comments:
            return comments[(klass.__name__, field)]
    return ""


INTRODUCTION = """\
Every key a cell file (`cell_configs/*.yaml`) may hold, section by section, with its type,
bounds, default and meaning. A file is read as plain data (no YAML aliases, merge keys or
keys given twice) and validated strictly: an unknown key, a value of the wrong type (`"0.3"`
is not a number, `true` is not 1) or a value out of bounds is an error that names its field
path. Unit suffixes: `_m` metres, `_deg` degrees, `_s` seconds, `_hz` hertz, `_px` pixels,
`_kg` kilograms, `_kg_m3` kilograms per cubic metre. Relative paths are relative to the cell
file's folder unless a key says otherwise. `executive validate CELL.yaml` checks a file;
`executive schema --out cell.schema.json` writes the same schema as JSON Schema for an
editor's completion (README, "Writing a cell file").

A few rules span several keys and are not in the types below: 2-4 shelf objects, skills in
the registered order (sweep, push, transport) and each at most once, each skill's bounds
complete and within its hard limits, unique camera names, no calibrated intrinsics on a
simulated cell. When the file is loaded it is also checked against the object catalog
(`cell_configs/catalog/objects.yaml`, relative to the cell file: known keys, each object in
its role, no deformable items, a shelf wide and deep enough for the objects upright, the item
and `min_free_slot_m`), a skill fallback must name a step of the cell, and every path it
names (demonstration, checkpoints, the second opinion's checkpoints) must exist.
"""


def render() -> str:
    """The reference's markdown text.

    Returns:
        The whole of ``docs/cell-schema.md``: an introduction, then one section per model
        of the schema, breadth first from the file's top level, each a table of its keys.
    """
    json_schema = ROOT_MODEL.model_json_schema()
    comments = field_comments(Path(schema.__file__).read_text())
    order, paths = _model_order(json_schema)
    # The module docstring's second paragraph names the frames (its first sentences repeat
    # what the introduction says about strictness and units).
    frames = _markdown((schema.__doc__ or "").split("\n\n")[1])
    frames = frames[frames.find("Frames:") :] if "Frames:" in frames else frames
    out = [
        "# Cell file reference",
        "",
        f"<!-- Generated from executive/config/schema.py by `{REGENERATE_COMMAND}`; do not edit. -->",
        "",
        INTRODUCTION,
        " ".join(frames.split()),
        "",
        "Sections: " + ", ".join(f"[{name}](#{name.lower()})" for name in order) + ".",
        "",
    ]
    for name in order:
        model_schema = json_schema if name == json_schema["title"] else json_schema["$defs"][name]
        model = _model_class(name)
        out.append(f"## {name}")
        out.append("")
        where = ", ".join(f"`{path}`" for path in paths[name]) if paths[name] != [""] else "the top level"
        out.append(f"At {where}.")
        out.append("")
        description = _markdown(model_schema.get("description", "").strip())
        for paragraph in description.split("\n\n"):
            if paragraph.strip():
                out.append(" ".join(paragraph.split()))
                out.append("")
        out.append("| key | type | default | meaning |")
        out.append("|---|---|---|---|")
        required = set(model_schema.get("required", []))
        for key, node in model_schema.get("properties", {}).items():
            meaning = _markdown(_comment(model, key, comments))
            if node.get("description"):
                meaning = f"{_markdown(node['description'])} {meaning}".strip()
            row = [f"`{key}`", _type_text(node), _default_text(node, key in required), meaning]
            out.append("| " + " | ".join(_cell(part) for part in row) + " |")
        out.append("")
    return "\n".join(out)


def main(argv: Sequence[str] | None = None) -> int:
    """Writes the reference (``docs/cell-schema.md`` unless ``--out`` says otherwise).

    Args:
        argv: command-line arguments (default: ``sys.argv[1:]``).

    Returns:
        The exit status, 0.
    """
    parser = argparse.ArgumentParser(
        prog="python -m executive.config.schema_reference",
        description="Write the cell-file reference generated from the schema.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--out", default=str(DEFAULT_OUTPUT), help="markdown file to write ('-': stdout)")
    args = parser.parse_args(argv)
    text = render()
    if args.out == "-":
        sys.stdout.write(text)
    else:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(text)
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
