"""Loading and validating cell files and the catalog, with one-line errors.

:func:`load_cell` is the only way the rest of the executive reads a cell file: it parses the
YAML, validates it against :class:`~executive.config.schema.CellConfig`, then applies the
rules that need the catalog (known catalog keys, roles, deformables, the free slot). Every
problem becomes one line ``field.path: reason`` inside a :class:`ConfigError`. The YAML is read
as plain data by :mod:`executive.config.strict_yaml` (no aliases, merge keys or keys given twice,
at most 1 MiB and 64 levels deep), so a hostile file is refused before it is expanded.

Relative paths inside a cell file (demonstration, checkpoints) are relative to the cell
file's folder; the catalog is ``catalog/objects.yaml`` beside the cell file.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml
from pydantic import BaseModel, ValidationError

from executive.config.catalog import Catalog, CatalogObject
from executive.config.messages import one_line
from executive.config.schema import CellConfig, ObjectChoice, SkillFallback
from executive.config.strict_yaml import (
    FileTooLargeError,
    RefusedYamlError,
    describe_non_file,
    describe_yaml_error,
    load_strict,
    read_limited_text,
)

if TYPE_CHECKING:  # NB: object_overrides imports this module
    from executive.config.object_overrides import ExactObjects

CATALOG_RELATIVE_PATH = Path("catalog") / "objects.yaml"
# The shipped dynamics checkpoints, {skill}_{kind}.pt (see models/checkpoints/README.md).
CHECKPOINT_DIR = Path(__file__).resolve().parents[2] / "models" / "checkpoints"


class ConfigError(Exception):
    """A cell or catalog file is unusable; ``problems`` holds one line per bad field."""

    def __init__(self, source: str | Path, problems: list[str]):
        # One line per problem, whatever a value or a key contained (e.g. a path with a newline).
        self.source = one_line(str(source))
        self.problems = [one_line(line) for line in problems]
        super().__init__("\n".join(f"{self.source}: {line}" for line in self.problems))


@dataclass(frozen=True)
class LoadedCell:
    """A validated cell file with what it refers to.

    Attributes:
        config: The parsed cell.
        catalog: The catalog objects the cell may use, by key.
        path: Where the cell file was read from.
        exact_objects: The objects that replaced the file's own
            (:func:`executive.config.object_overrides.cell_with_objects`); None: the file's.
    """

    config: CellConfig
    catalog: dict[str, CatalogObject]
    path: Path
    exact_objects: ExactObjects | None = None

    def resolve(self, relative: str) -> Path:
        """Resolves a path written in the cell file (relative to the file's folder)."""
        candidate = Path(relative)
        return candidate if candidate.is_absolute() else (self.path.parent / candidate)


def _is_union_tag(location: tuple[Any, ...], index: int) -> bool:
    """Whether ``location[index]`` is the tag pydantic inserts after a tagged union field."""
    item = location[index]
    if item in ("sim", "zenoh"):
        return index >= 1 and location[index - 1] == "backend"
    if item in ("named_fallback", "skill_fallback"):
        return index >= 2 and location[index - 2] == "fallbacks"
    return False


def _format_location(location: tuple[Any, ...]) -> str:
    parts: list[str] = []
    for index, item in enumerate(location):
        if isinstance(item, int):
            parts.append(f"[{item}]")
        elif not _is_union_tag(location, index):
            parts.append(("." if parts else "") + str(item))
    return "".join(parts) or "(top level)"


def _format_validation_error(error: ValidationError) -> list[str]:
    lines = []
    for detail in error.errors(include_url=False):
        message = detail["msg"]
        if message.startswith("Value error, "):
            message = message[len("Value error, ") :]
        if detail["type"] == "extra_forbidden":
            message = "unknown key"
        elif detail["type"] == "missing":
            message = "required field is missing"
        value = detail.get("input")
        if detail["type"] not in ("missing", "extra_forbidden") and not isinstance(value, (dict, list)):
            message = f"{message} (got {value!r})" if "(got" not in message else message
        lines.append(f"{_format_location(tuple(detail['loc']))}: {message}")
    return _deduplicate(lines)


def _deduplicate(lines: list[str]) -> list[str]:
    seen: set[str] = set()
    return [line for line in lines if not (line in seen or seen.add(line))]


def _read_yaml(path: Path) -> Any:
    """The data of a cell or catalog file, read by the strict loader (:mod:`.strict_yaml`)."""
    try:
        exists, is_file = path.exists(), path.is_file()
    except OSError as error:  # NB: a name too long for the file system is not "missing"
        raise ConfigError(path, [f"cannot read: {error.strerror}"]) from None
    if not exists:
        raise ConfigError(path, ["file not found"])
    if not is_file:
        raise ConfigError(path, ["not a file"])
    try:
        text = read_limited_text(path)
    except FileTooLargeError as error:
        raise ConfigError(path, [str(error)]) from None
    except UnicodeDecodeError:
        raise ConfigError(path, ["cannot read: not UTF-8 text"]) from None
    except OSError as error:
        raise ConfigError(path, [f"cannot read: {error}"]) from None
    try:
        data = load_strict(text)
    except RefusedYamlError as error:
        where, problem = describe_yaml_error(error)
        raise ConfigError(path, [f"{where}: {problem}" if where else problem]) from None
    except yaml.YAMLError as error:
        where, problem = describe_yaml_error(error)
        raise ConfigError(path, [f"bad YAML syntax: {where + ': ' if where else ''}{problem}"]) from None
    if not isinstance(data, dict):
        raise ConfigError(path, [f"expected a mapping at the top level (got {type(data).__name__})"])
    return data


def _parse(model: type[BaseModel], data: Any, source: Path) -> Any:
    try:
        return parse_data(model, data)
    except ValidationError as error:
        raise ConfigError(source, _format_validation_error(error)) from None


def parse_data(model: type[BaseModel], data: Any) -> Any:
    """Validates plain data (as read from YAML) against a strict config model.

    Goes through JSON so strict mode accepts lists for tuples; YAML values JSON cannot hold
    (dates) become strings, which the schema then rejects where it wants numbers.

    Raises:
        pydantic.ValidationError: The data breaks the schema.
    """
    return model.model_validate_json(json.dumps(data, default=str))


def load_catalog(path: str | Path) -> dict[str, CatalogObject]:
    """Reads and validates a catalog file.

    Raises:
        ConfigError: The file is missing, not YAML, or breaks the catalog schema.
    """
    path = Path(path)
    catalog: Catalog = _parse(Catalog, _read_yaml(path), path)
    return dict(catalog.objects)


def _object_extent_range(
    choice: ObjectChoice, catalog: dict[str, CatalogObject]
) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """(smallest, largest) full extent of an object choice along x, y, z (m)."""
    if choice.catalog is not None:
        size = catalog[choice.catalog].size_m
        return size, size
    assert choice.random_box is not None
    return choice.random_box.size_m.min, choice.random_box.size_m.max


def catalog_problems(config: CellConfig, catalog: dict[str, CatalogObject]) -> list[str]:
    """Problems of ``config`` that need the catalog (keys, roles, deformables, free slot)."""
    problems: list[str] = []
    placed = [(f"shelf_objects.objects[{i}]", c, "shelf") for i, c in enumerate(config.shelf_objects.objects)]
    placed.append(("table_item.object", config.table_item.object, "table"))
    for where, choice, role in placed:
        if choice.catalog is None:
            continue
        entry = catalog.get(choice.catalog)
        if entry is None:
            problems.append(f"{where}.catalog: unknown catalog object {choice.catalog!r}")
        elif entry.deformable:
            problems.append(
                f"{where}.catalog: {choice.catalog!r} is deformable; deformable objects are not simulated yet"
            )
        elif entry.role != role:
            problems.append(
                f"{where}.catalog: {choice.catalog!r} is a {entry.role} object (its catalog "
                f"size describes that pose), not a {role} object"
            )
    if problems:
        return problems

    # Upright objects side by side plus the stowed item must leave the required slot.
    thickest_objects_m = sum(
        _object_extent_range(choice, catalog)[1][1] for choice in config.shelf_objects.objects
    )
    thickest_item_m = _object_extent_range(config.table_item.object, catalog)[1][2]
    needed_m = thickest_objects_m + thickest_item_m + config.shelf_objects.min_free_slot_m
    if needed_m > config.shelf.width_m + 1e-9:
        problems.append(
            f"shelf.width_m: {config.shelf.width_m} m cannot hold the objects upright "
            f"({thickest_objects_m:.3f} m at their thickest) plus the item "
            f"({thickest_item_m:.3f} m) and the free slot ({config.shelf_objects.min_free_slot_m} m)"
        )
    deepest_m = max(_object_extent_range(choice, catalog)[1][0] for choice in config.shelf_objects.objects)
    if deepest_m > config.shelf.depth_m:
        problems.append(
            f"shelf.depth_m: {config.shelf.depth_m} m is shallower than the deepest shelf "
            f"object ({deepest_m:.3f} m)"
        )
    return problems


def _fallback_problems(config: CellConfig) -> list[str]:
    """A skill fallback must name a step of the cell: it reuses that step's bounds."""
    steps = {step.skill for step in config.skills}
    return [
        f"skills[{index}].fallbacks[{position}].skill: {fallback.skill!r} is not a step of "
        "this cell (a fallback skill reuses its step's bounds)"
        for index, step in enumerate(config.skills)
        for position, fallback in enumerate(step.fallbacks)
        if isinstance(fallback, SkillFallback) and fallback.skill not in steps
    ]


def _path_problems(loaded: LoadedCell) -> list[str]:
    problems = []
    config = loaded.config
    named = [("demonstration", config.demonstration)] + [
        (f"model.checkpoints.{skill}", checkpoint) for skill, checkpoint in config.model.checkpoints.items()
    ]
    for field, relative in named:
        if relative is None:
            continue
        resolved = loaded.resolve(relative)
        try:
            exists, is_file = resolved.exists(), resolved.is_file()
        except OSError as error:  # a name too long for the file system
            problems.append(f"{field}: cannot use this path ({error.strerror}: {relative})")
            continue
        if not exists:
            problems.append(f"{field}: file not found ({relative})")
        elif not is_file:
            problems.append(f"{field}: not a regular file ({describe_non_file(resolved)}: {relative})")
    kind = config.model.second_opinion
    if kind is not None:
        missing = [s.skill for s in config.skills if not (CHECKPOINT_DIR / f"{s.skill}_{kind}.pt").is_file()]
        if missing:
            problems.append(
                f"model.second_opinion: no {', '.join(missing)} checkpoint of kind {kind!r} "
                f"(models/checkpoints/{{skill}}_{kind}.pt)"
            )
    return problems


def load_cell(path: str | Path) -> LoadedCell:
    """Reads, parses and cross-checks a cell file.

    Args:
        path: The cell YAML file.

    Returns:
        The validated cell with its catalog.

    Raises:
        ConfigError: With one line per problem, naming each field by its path.
    """
    path = Path(path)
    data = _read_yaml(path)
    config: CellConfig = _parse(CellConfig, data, path)
    catalog = load_catalog(path.parent / CATALOG_RELATIVE_PATH)
    loaded = LoadedCell(config=config, catalog=catalog, path=path)
    problems = _fallback_problems(config) + catalog_problems(config, catalog) + _path_problems(loaded)
    if problems:
        raise ConfigError(path, problems)
    return loaded
