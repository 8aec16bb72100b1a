"""Unit tests of the cell schema and its loader (``executive/config/{schema,loading}.py``).

Mutations start from ``cell_configs/shelf_035.yaml`` and are written, with a copy of the
catalog at ``catalog/objects.yaml``, into a pytest tmp dir. Every rejected input must give
one-line problems ``field.path: reason``; most cases check that the only problem names
exactly the expected path.
"""

from __future__ import annotations

import copy
import math
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import yaml

from executive.config.loading import ConfigError, LoadedCell, load_cell
from executive.config.schema import MAX_SHELF_OBJECTS, MIN_SHELF_OBJECTS, SHELF_WIDTH_MAX_M, SHELF_WIDTH_MIN_M

REPO_ROOT = Path(__file__).resolve().parents[2]
CELL_DIR = REPO_ROOT / "cell_configs"
CELL_FILES = sorted(CELL_DIR.glob("*.yaml"))
BASE_CELL = CELL_DIR / "shelf_035.yaml"
CATALOG_FILE = CELL_DIR / "catalog" / "objects.yaml"

DELETE = object()  # marker: remove the key instead of setting it


# ---------------------------------------------------------------------------------------
# Helpers


@pytest.fixture(scope="module")
def base_data() -> dict[str, Any]:
    return yaml.safe_load(BASE_CELL.read_text(encoding="utf-8"))


@pytest.fixture
def cell_dir(tmp_path: Path) -> Path:
    """A folder laid out like cell_configs/: the catalog beside the cell files."""
    (tmp_path / "catalog").mkdir()
    shutil.copyfile(CATALOG_FILE, tmp_path / "catalog" / "objects.yaml")
    shutil.copytree(CELL_DIR / "demos", tmp_path / "demos", dirs_exist_ok=True)
    return tmp_path


def write_cell(folder: Path, data: Any, name: str = "cell.yaml") -> Path:
    path = folder / name
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def set_at(data: Any, keys: tuple[Any, ...], value: Any) -> None:
    """Sets (or with DELETE removes) ``data[k0][k1]...[kn]``."""
    target = data
    for key in keys[:-1]:
        target = target[key]
    if value is DELETE:
        del target[keys[-1]]
    else:
        target[keys[-1]] = value


def path_of(problem: str) -> str:
    return problem.split(": ", 1)[0]


def assert_well_formed(error: ConfigError, source: Path) -> None:
    """One line per problem, no traceback or pydantic URL, str() prefixes the file."""
    assert error.problems, "a ConfigError must carry at least one problem"
    for problem in error.problems:
        assert isinstance(problem, str)
        assert "\n" not in problem and "\r" not in problem, repr(problem)
        assert problem and problem == problem.strip(), repr(problem)
        assert "Traceback" not in problem, repr(problem)
        assert "errors.pydantic.dev" not in problem, repr(problem)
        assert "For further information" not in problem, repr(problem)
    assert error.source == str(source)
    assert str(error).split("\n") == [f"{source}: {problem}" for problem in error.problems]


def load_problems(path: Path) -> list[str]:
    with pytest.raises(ConfigError) as info:
        load_cell(path)
    assert_well_formed(info.value, path)
    return info.value.problems


def mutated(base: dict[str, Any], *edits: tuple[tuple[Any, ...], Any]) -> dict[str, Any]:
    data = copy.deepcopy(base)
    for keys, value in edits:
        set_at(data, keys, value)
    return data


# ---------------------------------------------------------------------------------------
# 1. The real cell files


def test_cell_files_are_found() -> None:
    names = {path.stem for path in CELL_FILES}
    assert {"shelf_035", "shelf_018", *(f"setup_{c}" for c in "abcdef")} <= names


@pytest.mark.parametrize("cell_file", CELL_FILES, ids=[p.stem for p in CELL_FILES])
def test_real_cell_file_loads(cell_file: Path) -> None:
    loaded = load_cell(cell_file)
    assert isinstance(loaded, LoadedCell)
    assert loaded.path == cell_file
    config = loaded.config
    assert MIN_SHELF_OBJECTS == 2 and MAX_SHELF_OBJECTS == 4
    assert 2 <= len(config.shelf_objects.objects) <= 4
    assert SHELF_WIDTH_MIN_M == 0.18 and SHELF_WIDTH_MAX_M == 0.35
    assert 0.18 <= config.shelf.width_m <= 0.35
    # Every catalog key it uses resolves in the catalog it was loaded with.
    for choice in [*config.shelf_objects.objects, config.table_item.object]:
        if choice.catalog is not None:
            assert choice.catalog in loaded.catalog


def test_base_cell_parses_as_written(base_data: dict[str, Any]) -> None:
    # Values come through parsing unchanged (compared with the raw YAML, not retyped).
    config = load_cell(BASE_CELL).config
    assert config.cell_id == base_data["cell_id"] == "shelf_035"
    assert config.shelf.width_m == base_data["shelf"]["width_m"]
    assert len(config.shelf_objects.objects) == len(base_data["shelf_objects"]["objects"])
    assert [step.skill for step in config.skills] == [step["skill"] for step in base_data["skills"]]
    for step, raw in zip(config.skills, base_data["skills"], strict=True):
        assert step.bounds == {name: tuple(pair) for name, pair in raw["bounds"].items()}
        assert step.max_duration_s == raw["max_duration_s"]
        for fallback, raw_fallback in zip(step.fallbacks, raw.get("fallbacks", []), strict=True):
            if isinstance(raw_fallback, str):
                assert fallback == raw_fallback
            else:
                assert fallback.skill == raw_fallback["skill"]
    assert [camera.name for camera in config.cameras] == [camera["name"] for camera in base_data["cameras"]]
    assert config.backend.kind == base_data["backend"]["kind"]


def test_unmodified_copy_loads_from_tmp(cell_dir: Path, base_data: dict[str, Any]) -> None:
    # Guards the mutation tests: the base itself must load when written the same way.
    loaded = load_cell(write_cell(cell_dir, base_data))
    assert loaded.config.cell_id == "shelf_035"


# ---------------------------------------------------------------------------------------
# 2. File-level problems


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nope.yaml"
    problems = load_problems(path)
    assert problems == ["file not found"]
    with pytest.raises(ConfigError) as info:
        load_cell(path)
    assert str(info.value) == f"{path}: file not found"


def test_directory_instead_of_file(tmp_path: Path) -> None:
    folder = tmp_path / "cell.yaml"
    folder.mkdir()
    assert load_problems(folder) == ["not a file"]


@pytest.mark.parametrize(
    ("text", "line"),
    [
        ("cell_id: x\nshelf:\n\twidth_m: 0.3\n", 3),
        ("cell_id: x\nshelf: {width_m: 0.3\nskills: []\n", 3),
        ("cell_id: x\nshelf: a: b\n", 2),
    ],
    ids=["tab", "unclosed_flow_mapping", "nested_colon"],
)
def test_bad_yaml_syntax(tmp_path: Path, text: str, line: int) -> None:
    path = tmp_path / "cell.yaml"
    path.write_text(text, encoding="utf-8")
    problems = load_problems(path)
    assert len(problems) == 1
    assert problems[0].startswith("bad YAML syntax")
    assert f"line {line}" in problems[0]


@pytest.mark.parametrize(
    ("text", "type_name"),
    [("- a\n- b\n", "list"), ("", "NoneType"), ("42\n", "int"), ("just text\n", "str")],
    ids=["list", "empty", "int", "str"],
)
def test_top_level_not_a_mapping(tmp_path: Path, text: str, type_name: str) -> None:
    path = tmp_path / "cell.yaml"
    path.write_text(text, encoding="utf-8")
    problems = load_problems(path)
    assert len(problems) == 1
    assert "expected a mapping at the top level" in problems[0]
    assert type_name in problems[0]


def test_top_level_list_of_the_real_cell(cell_dir: Path, base_data: dict[str, Any]) -> None:
    problems = load_problems(write_cell(cell_dir, [base_data]))
    assert len(problems) == 1 and "mapping" in problems[0] and "list" in problems[0]


def test_missing_catalog_beside_cell(tmp_path: Path, base_data: dict[str, Any]) -> None:
    path = write_cell(tmp_path, base_data)
    with pytest.raises(ConfigError) as info:
        load_cell(path)
    catalog_path = tmp_path / "catalog" / "objects.yaml"
    assert_well_formed(info.value, catalog_path)
    assert info.value.problems == ["file not found"]


# ---------------------------------------------------------------------------------------
# 3. One bad field -> exactly one problem naming exactly its path


def _five_objects(data: dict[str, Any]) -> None:
    data["shelf_objects"]["objects"] = [copy.deepcopy(data["shelf_objects"]["objects"][0]) for _ in range(5)]


def _one_object(data: dict[str, Any]) -> None:
    data["shelf_objects"]["objects"] = data["shelf_objects"]["objects"][:1]


def _skills_reordered(*order: int) -> Callable[[dict[str, Any]], None]:
    def edit(data: dict[str, Any]) -> None:
        data["skills"] = [copy.deepcopy(data["skills"][i]) for i in order]

    return edit


def _edits(*pairs: tuple[tuple[Any, ...], Any]) -> Callable[[dict[str, Any]], None]:
    def edit(data: dict[str, Any]) -> None:
        for keys, value in pairs:
            set_at(data, keys, value)

    return edit


def _look_at_own_position(index: int) -> Callable[[dict[str, Any]], None]:
    def edit(data: dict[str, Any]) -> None:
        camera = data["cameras"][index]
        camera["look_at_in_world_m"] = list(camera["position_in_world_m"])

    return edit


ZENOH_OK = {"kind": "zenoh", "endpoints": ["tcp/127.0.0.1:7447"], "key_prefix": "stow/cell_1"}
OBJ0 = ("shelf_objects", "objects", 0)

# (id, edit, expected path, text the reason must contain)
BAD_CASES: list[tuple[str, Callable[[dict[str, Any]], None], str, str]] = [
    ("unknown_top_level_key", _edits((("colour",), "red")), "colour", "unknown key"),
    ("unknown_nested_key", _edits((("shelf", "colour"), "red")), "shelf.colour", "unknown key"),
    (
        "unknown_deep_key",
        _edits(((*OBJ0, "random_box", "size_m", "colour"), 1)),
        "shelf_objects.objects[0].random_box.size_m.colour",
        "unknown key",
    ),
    ("missing_section", _edits((("shelf",), DELETE)), "shelf", "required field is missing"),
    ("missing_width", _edits((("shelf", "width_m"), DELETE)), "shelf.width_m", "required field is missing"),
    ("width_too_wide", _edits((("shelf", "width_m"), 0.5)), "shelf.width_m", "0.18-0.35"),
    ("width_too_narrow", _edits((("shelf", "width_m"), 0.1)), "shelf.width_m", "0.18-0.35"),
    ("width_just_above", _edits((("shelf", "width_m"), 0.3501)), "shelf.width_m", "0.18-0.35"),
    ("width_string", _edits((("shelf", "width_m"), "wide")), "shelf.width_m", "valid number"),
    ("width_nan", _edits((("shelf", "width_m"), math.nan)), "shelf.width_m", "0.18-0.35"),
    ("width_inf", _edits((("shelf", "width_m"), math.inf)), "shelf.width_m", "0.18-0.35"),
    ("width_list", _edits((("shelf", "width_m"), [0.3])), "shelf.width_m", "valid number"),
    (
        "negative_density",
        _edits(((*OBJ0, "random_box", "density_kg_m3"), {"min": -5.0, "max": 300.0})),
        "shelf_objects.objects[0].random_box.density_kg_m3",
        "positive",
    ),
    (
        "zero_density",
        _edits(((*OBJ0, "random_box", "density_kg_m3"), {"min": 0.0, "max": 300.0})),
        "shelf_objects.objects[0].random_box.density_kg_m3",
        "positive",
    ),
    (
        "density_min_above_max",
        _edits(((*OBJ0, "random_box", "density_kg_m3"), {"min": 300.0, "max": 50.0})),
        "shelf_objects.objects[0].random_box.density_kg_m3",
        "must not exceed",
    ),
    (
        "size_min_above_max",
        _edits(((*OBJ0, "random_box", "size_m"), {"min": [0.12, 0.06, 0.24], "max": [0.20, 0.05, 0.30]})),
        "shelf_objects.objects[0].random_box.size_m",
        "must not exceed max y",
    ),
    (
        "size_negative",
        _edits(((*OBJ0, "random_box", "size_m", "min"), [0.12, -0.03, 0.24])),
        "shelf_objects.objects[0].random_box.size_m.min[1]",
        "greater than 0",
    ),
    (
        "tilt_min_above_max",
        _edits((("shelf_objects", "tilt_deg"), {"min": 30.0, "max": 18.0})),
        "shelf_objects.tilt_deg",
        "must not exceed",
    ),
    (
        "tilt_above_60",
        _edits((("shelf_objects", "tilt_deg"), {"min": 18.0, "max": 61.0})),
        "shelf_objects.tilt_deg",
        "0-60",
    ),
    (
        "table_yaw_min_above_max",
        _edits((("table_item", "yaw_deg"), {"min": 3.0, "max": -3.0})),
        "table_item.yaw_deg",
        "must not exceed",
    ),
    ("one_shelf_object", _one_object, "shelf_objects.objects", "2-4"),
    ("five_shelf_objects", _five_objects, "shelf_objects.objects", "2-4"),
    (
        "catalog_and_random_box",
        _edits(((*OBJ0, "catalog"), "book")),
        "shelf_objects.objects[0]",
        "exactly one",
    ),
    ("neither_catalog_nor_random_box", _edits((OBJ0, {})), "shelf_objects.objects[0]", "exactly one"),
    (
        "neither_but_tilt",
        _edits((OBJ0, {"tilt_deg": {"min": 5.0, "max": 10.0}})),
        "shelf_objects.objects[0]",
        "exactly one",
    ),
    (
        "unknown_catalog_key",
        _edits((OBJ0, {"catalog": "banana"})),
        "shelf_objects.objects[0].catalog",
        "unknown catalog object",
    ),
    (
        "unknown_catalog_key_on_table",
        _edits((("table_item", "object"), {"catalog": "banana"})),
        "table_item.object.catalog",
        "unknown catalog object",
    ),
    (
        "table_object_on_shelf",
        _edits((("shelf_objects", "objects", 1), {"catalog": "amazon_box"})),
        "shelf_objects.objects[1].catalog",
        "table object",
    ),
    (
        "shelf_object_on_table",
        _edits((("table_item", "object"), {"catalog": "book"})),
        "table_item.object.catalog",
        "shelf object",
    ),
    (
        "plush_toy_on_table",
        _edits((("table_item", "object"), {"catalog": "blue_plush_toy"})),
        "table_item.object.catalog",
        "deformable",
    ),
    (
        "plush_toy_on_shelf",
        _edits((OBJ0, {"catalog": "red_plush_toy"})),
        "shelf_objects.objects[0].catalog",
        "deformable",
    ),
    ("transport_before_push", _skills_reordered(0, 2, 1), "skills", "order"),
    ("push_before_sweep", _skills_reordered(1, 0, 2), "skills", "order"),
    ("duplicate_skill", _skills_reordered(0, 0), "skills", "once"),
    ("duplicate_skill_not_adjacent", _skills_reordered(0, 1, 2, 0), "skills", "once"),
    ("empty_skills", _edits((("skills",), [])), "skills", "at least 1"),
    ("unknown_skill", _edits((("skills", 0, "skill"), "fly")), "skills[0].skill", "sweep"),
    (
        "fallback_outside_vocabulary",
        _edits((("skills", 2, "fallbacks"), [{"skill": "sweep"}, "pray"])),
        "skills[2].fallbacks[1]",
        "pray",
    ),
    (
        "fallback_unknown_skill",
        _edits((("skills", 2, "fallbacks"), [{"skill": "jump"}])),
        "skills[2].fallbacks[0].skill",
        "jump",
    ),
    (
        "fallback_unknown_key",
        _edits((("skills", 2, "fallbacks"), [{"skill": "sweep", "colour": 1}])),
        "skills[2].fallbacks[0].colour",
        "unknown key",
    ),
    (
        "fallback_bounds_unknown_parameter",
        _edits((("skills", 2, "fallbacks"), [{"skill": "sweep", "bounds": {"x_m": [0.0, 0.1]}}])),
        "skills[2].fallbacks[0].bounds",
        "unknown sweep parameter",
    ),
    (
        "fallback_bounds_outside_hard_limits",
        _edits((("skills", 2, "fallbacks"), [{"skill": "sweep", "bounds": {"h_m": [0.0, 0.5]}}])),
        "skills[2].fallbacks[0].bounds",
        "hard limits",
    ),
    (
        "fallback_planner_unknown_optimizer",
        _edits((("skills", 2, "fallbacks"), [{"skill": "sweep", "planner": {"optimizer": "guess"}}])),
        "skills[2].fallbacks[0].planner.optimizer",
        "guess",
    ),
    (
        "bounds_unknown_parameter",
        _edits((("skills", 0, "bounds", "zz_m"), [0.0, 1.0])),
        "skills[0].bounds",
        "unknown sweep parameter",
    ),
    (
        "bounds_push_parameter_on_sweep",
        _edits((("skills", 0, "bounds", "x_m"), [0.0, 0.1])),
        "skills[0].bounds",
        "x_m",
    ),
    (
        "bounds_missing_parameter",
        _edits((("skills", 1, "bounds", "d_m"), DELETE)),
        "skills[1].bounds",
        "missing bounds for push parameter(s) ['d_m']",
    ),
    (
        "bounds_above_hard_max",
        _edits((("skills", 0, "bounds", "h_m"), [0.03, 0.31])),
        "skills[0].bounds",
        "hard limits",
    ),
    (
        "bounds_below_hard_min",
        _edits((("skills", 2, "bounds", "theta_deg"), [-90.5, 20.0])),
        "skills[2].bounds",
        "hard limits",
    ),
    (
        "planner_prior_unknown",
        _edits((("planner", "prior"), "demonstration")),
        "planner.prior",
        "'heuristic' or 'none'",
    ),
    (
        "planner_prior_fraction_above_one",
        _edits((("planner", "prior_fraction"), 1.5)),
        "planner.prior_fraction",
        "less than or equal to 1",
    ),
    (
        "planner_negative_workers",
        _edits((("planner", "workers"), -1)),
        "planner.workers",
        "greater than or equal to 0",
    ),
    (
        "planner_workers_not_a_count",
        _edits((("planner", "workers"), 1.5)),
        "planner.workers",
        "integer",
    ),
    (
        "model_compile_not_a_bool",
        _edits((("model", "compile"), "sometimes")),
        "model.compile",
        "boolean",
    ),
    (
        "bounds_min_above_max",
        _edits((("skills", 0, "bounds", "h_m"), [0.08, 0.03])),
        "skills[0].bounds",
        "must not exceed",
    ),
    (
        "bounds_nan",
        _edits((("skills", 0, "bounds", "h_m"), [math.nan, 0.08])),
        "skills[0].bounds.h_m[0]",
        "finite",
    ),
    (
        "bounds_three_values",
        _edits((("skills", 0, "bounds", "h_m"), [0.03, 0.05, 0.08])),
        "skills[0].bounds.h_m",
        "2 items",
    ),
    (
        "max_duration_zero",
        _edits((("skills", 0, "max_duration_s"), 0)),
        "skills[0].max_duration_s",
        "greater than 0",
    ),
    (
        "zenoh_bad_endpoint",
        _edits((("backend",), {**ZENOH_OK, "endpoints": ["127.0.0.1 7447"]})),
        "backend.endpoints[0]",
        "pattern",
    ),
    (
        "zenoh_endpoint_without_port",
        _edits((("backend",), {**ZENOH_OK, "endpoints": ["tcp/127.0.0.1:7447", "tcp/127.0.0.1"]})),
        "backend.endpoints[1]",
        "pattern",
    ),
    (
        "zenoh_no_endpoints",
        _edits((("backend",), {**ZENOH_OK, "endpoints": []})),
        "backend.endpoints",
        "at least 1",
    ),
    (
        "zenoh_missing_key_prefix",
        _edits(
            (("backend", "kind"), "zenoh"),
            (("backend", "control_rate_hz"), DELETE),
            (("backend", "endpoints"), ["tcp/127.0.0.1:7447"]),
        ),
        "backend.key_prefix",
        "required field is missing",
    ),
    (
        "zenoh_bad_key_prefix",
        _edits((("backend",), {**ZENOH_OK, "key_prefix": "stow//cell 1"})),
        "backend.key_prefix",
        "pattern",
    ),
    (
        "zenoh_sim_only_key",
        _edits((("backend",), {**ZENOH_OK, "control_rate_hz": 20})),
        "backend.control_rate_hz",
        "unknown key",
    ),
    ("backend_unknown_kind", _edits((("backend", "kind"), "ros")), "backend", "ros"),
    (
        "sim_control_rate_too_high",
        _edits((("backend", "control_rate_hz"), 1000)),
        "backend.control_rate_hz",
        "500",
    ),
    (
        "demonstration_missing",
        _edits((("demonstration",), "demos/nope.npz")),
        "demonstration",
        "file not found",
    ),
    (
        "checkpoint_missing",
        _edits((("model",), {"kind": "ours", "checkpoints": {"push": "models/nope.pt"}})),
        "model.checkpoints.push",
        "file not found",
    ),
    (
        "shelf_too_narrow_for_objects",
        _edits((("shelf", "width_m"), 0.2)),
        "shelf.width_m",
        "cannot hold",
    ),
    (
        "shelf_too_shallow_for_objects",
        _edits((("shelf", "depth_m"), 0.15)),
        "shelf.depth_m",
        "shallower",
    ),
    ("camera_look_at_equals_position", _look_at_own_position(1), "cameras[1]", "must differ"),
    ("duplicate_camera_names", _edits((("cameras", 1, "name"), "top")), "cameras", "unique"),
    ("camera_bad_name", _edits((("cameras", 0, "name"), "Top Cam")), "cameras[0].name", "pattern"),
    ("no_cameras", _edits((("cameras",), [])), "cameras", "at least 1"),
    (
        "camera_resolution_too_small",
        _edits((("cameras", 0, "resolution_px"), [8, 240])),
        "cameras[0].resolution_px[0]",
        "16",
    ),
    ("bad_cell_id", _edits((("cell_id",), "shelf 035")), "cell_id", "pattern"),
    ("negative_seed", _edits((("seed",), -1)), "seed", "greater than or equal to 0"),
    (
        "vector_too_short",
        _edits((("shelf", "pose", "position_in_world_m"), [0.0, 0.0])),
        "shelf.pose.position_in_world_m[2]",
        "required field is missing",
    ),
]


@pytest.mark.parametrize(
    ("edit", "expected_path", "reason"),
    [case[1:] for case in BAD_CASES],
    ids=[case[0] for case in BAD_CASES],
)
def test_bad_input_names_exactly_its_field(
    cell_dir: Path,
    base_data: dict[str, Any],
    edit: Callable[[dict[str, Any]], None],
    expected_path: str,
    reason: str,
) -> None:
    data = copy.deepcopy(base_data)
    edit(data)
    problems = load_problems(write_cell(cell_dir, data))
    assert [path_of(p) for p in problems] == [expected_path], problems
    assert reason in problems[0].split(": ", 1)[1], problems


def test_bad_case_ids_are_unique() -> None:
    ids = [case[0] for case in BAD_CASES]
    assert len(ids) == len(set(ids))


def test_width_reason_states_the_value(cell_dir: Path, base_data: dict[str, Any]) -> None:
    problems = load_problems(write_cell(cell_dir, mutated(base_data, (("shelf", "width_m"), 0.5))))
    assert problems == ["shelf.width_m: must be within 0.18-0.35 m (got 0.5 m)"]


def test_unknown_key_reason_is_exactly_unknown_key(cell_dir: Path, base_data: dict[str, Any]) -> None:
    problems = load_problems(write_cell(cell_dir, mutated(base_data, (("shelf", "colour"), "red"))))
    assert problems == ["shelf.colour: unknown key"]


def test_str_of_error_prefixes_every_line_with_the_file(cell_dir: Path, base_data: dict[str, Any]) -> None:
    path = write_cell(cell_dir, mutated(base_data, (("shelf", "width_m"), 0.5), (("shelf", "colour"), "red")))
    with pytest.raises(ConfigError) as info:
        load_cell(path)
    lines = str(info.value).splitlines()
    assert len(lines) == 2
    assert all(line.startswith(f"{path}: ") for line in lines)


# ---------------------------------------------------------------------------------------
# 4. Inputs that must load


def test_zenoh_backend_loads(cell_dir: Path, base_data: dict[str, Any]) -> None:
    data = mutated(
        base_data,
        (
            ("backend",),
            {**ZENOH_OK, "endpoints": ["tcp/127.0.0.1:7447", "udp/[::1]:7448", "quic/robot.local:1"]},
        ),
    )
    backend = load_cell(write_cell(cell_dir, data)).config.backend
    assert backend.kind == "zenoh"
    assert backend.endpoints == ["tcp/127.0.0.1:7447", "udp/[::1]:7448", "quic/robot.local:1"]
    assert backend.key_prefix == "stow/cell_1"


def test_backend_defaults_to_sim(cell_dir: Path, base_data: dict[str, Any]) -> None:
    data = mutated(base_data, (("backend",), DELETE))
    assert load_cell(write_cell(cell_dir, data)).config.backend.kind == "sim"


def test_existing_demonstration_loads_and_resolves(cell_dir: Path, base_data: dict[str, Any]) -> None:
    (cell_dir / "demos").mkdir(exist_ok=True)
    (cell_dir / "demos" / "demo.npz").write_bytes(b"")
    loaded = load_cell(write_cell(cell_dir, mutated(base_data, (("demonstration",), "demos/demo.npz"))))
    assert loaded.resolve(loaded.config.demonstration) == cell_dir / "demos" / "demo.npz"


def test_demonstration_is_relative_to_the_cell_file_not_the_cwd(
    cell_dir: Path,
    base_data: dict[str, Any],
    tmp_path_factory: pytest.TempPathFactory,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    elsewhere = tmp_path_factory.mktemp("cwd")
    (elsewhere / "demo.npz").write_bytes(b"")
    monkeypatch.chdir(elsewhere)
    problems = load_problems(write_cell(cell_dir, mutated(base_data, (("demonstration",), "demo.npz"))))
    assert [path_of(p) for p in problems] == ["demonstration"]


def test_absolute_demonstration_path_loads(
    cell_dir: Path, base_data: dict[str, Any], tmp_path_factory: pytest.TempPathFactory
) -> None:
    demo = tmp_path_factory.mktemp("abs") / "demo.npz"
    demo.write_bytes(b"")
    loaded = load_cell(write_cell(cell_dir, mutated(base_data, (("demonstration",), str(demo)))))
    assert loaded.resolve(str(demo)) == demo


def test_a_demonstration_folder_is_not_a_file(cell_dir: Path, base_data: dict[str, Any]) -> None:
    (cell_dir / "demos").mkdir(exist_ok=True)
    problems = load_problems(write_cell(cell_dir, mutated(base_data, (("demonstration",), "demos"))))
    assert [path_of(p) for p in problems] == ["demonstration"]
    assert "not a regular file (a directory: demos)" in problems[0]


def test_skill_fallback_with_partial_bounds_loads(cell_dir: Path, base_data: dict[str, Any]) -> None:
    fallbacks = [{"skill": "sweep", "bounds": {"h_m": [0.0, 0.1]}, "planner": {"samples": 50}}, "abort"]
    config = load_cell(
        write_cell(cell_dir, mutated(base_data, (("skills", 2, "fallbacks"), fallbacks)))
    ).config
    first, second = config.skills[2].fallbacks
    assert first.skill == "sweep" and first.bounds == {"h_m": (0.0, 0.1)} and first.planner.samples == 50
    assert second == "abort"


@pytest.mark.parametrize(
    "order", [(0,), (1,), (2,), (0, 1), (0, 2), (1, 2), (0, 1, 2)], ids=lambda o: "-".join(map(str, o))
)
def test_ordered_skill_subsets_load(
    cell_dir: Path, base_data: dict[str, Any], order: tuple[int, ...]
) -> None:
    data = copy.deepcopy(base_data)
    _skills_reordered(*order)(data)
    # A skill fallback must name a step of the cell; drop those the subset lacks.
    kept = {step["skill"] for step in data["skills"]}
    for step in data["skills"]:
        step["fallbacks"] = [f for f in step["fallbacks"] if not isinstance(f, dict) or f["skill"] in kept]
    names = [step.skill for step in load_cell(write_cell(cell_dir, data)).config.skills]
    assert names == [("sweep", "push", "transport")[i] for i in order]


def test_fallback_skill_must_be_a_step(cell_dir: Path, base_data: dict[str, Any]) -> None:
    # Without a sweep step, a {skill: sweep} fallback has no bounds to reuse.
    data = copy.deepcopy(base_data)
    _skills_reordered(1, 2)(data)
    problems = load_problems(write_cell(cell_dir, data))
    assert problems == [
        "skills[1].fallbacks[0].skill: 'sweep' is not a step of this cell (a fallback skill reuses its step's bounds)"
    ]


@pytest.mark.parametrize("count", [2, 4])
def test_two_and_four_shelf_objects_load(cell_dir: Path, base_data: dict[str, Any], count: int) -> None:
    data = copy.deepcopy(base_data)
    data["shelf_objects"]["objects"] = [
        copy.deepcopy(data["shelf_objects"]["objects"][0]) for _ in range(count)
    ]
    loaded = load_cell(write_cell(cell_dir, data))
    assert len(loaded.config.shelf_objects.objects) == count


@pytest.mark.parametrize("width", [0.18, 0.35])
def test_width_limits_are_inclusive(cell_dir: Path, base_data: dict[str, Any], width: float) -> None:
    # Two thin boxes so that the free-slot rule is met at 0.18 m as well.
    data = copy.deepcopy(base_data)
    data["shelf_objects"]["objects"] = data["shelf_objects"]["objects"][:2]
    data["shelf"]["width_m"] = width
    assert load_cell(write_cell(cell_dir, data)).config.shelf.width_m == width


# ---------------------------------------------------------------------------------------
# 5. The free-slot rule: sum of objects' max thickness + item max thickness + slot <= width


def _needed_width_m(data: dict[str, Any]) -> float:
    """The free-slot rule, recomputed from the raw YAML: max thicknesses + item + slot."""
    catalog = yaml.safe_load(CATALOG_FILE.read_text(encoding="utf-8"))["objects"]

    def largest(choice: dict[str, Any]) -> list[float]:
        if "catalog" in choice:
            return catalog[choice["catalog"]]["size_m"]
        return choice["random_box"]["size_m"]["max"]

    section = data["shelf_objects"]
    objects_m = sum(largest(choice)[1] for choice in section["objects"])
    item_m = largest(data["table_item"]["object"])[2]
    return objects_m + item_m + section.get("min_free_slot_m", 0.02)


def test_free_slot_boundary_uses_max_thickness(cell_dir: Path, base_data: dict[str, Any]) -> None:
    needed = _needed_width_m(base_data)  # shelf_035 as committed: 3 x 0.05 + 0.05 + 0.02 = 0.22 m
    assert 0.18 < needed - 0.001 and needed <= 0.35
    loaded = load_cell(write_cell(cell_dir, mutated(base_data, (("shelf", "width_m"), needed))))
    assert loaded.config.shelf.width_m == needed
    problems = load_problems(write_cell(cell_dir, mutated(base_data, (("shelf", "width_m"), needed - 0.001))))
    assert [path_of(p) for p in problems] == ["shelf.width_m"]
    assert "cannot hold" in problems[0]


def test_free_slot_counts_min_free_slot(cell_dir: Path, base_data: dict[str, Any]) -> None:
    needed = _needed_width_m(base_data)
    slot = base_data["shelf_objects"].get("min_free_slot_m", 0.02)
    data = mutated(
        base_data, (("shelf", "width_m"), needed), (("shelf_objects", "min_free_slot_m"), slot + 0.001)
    )
    assert [path_of(p) for p in load_problems(write_cell(cell_dir, data))] == ["shelf.width_m"]
    data = mutated(
        base_data, (("shelf", "width_m"), needed - 0.01), (("shelf_objects", "min_free_slot_m"), slot - 0.01)
    )
    assert load_cell(write_cell(cell_dir, data)).config.shelf.width_m == needed - 0.01


def test_free_slot_counts_the_item_thickness_not_its_length(
    cell_dir: Path, base_data: dict[str, Any]
) -> None:
    # A thicker item (z) must tip the balance; its long axis (y) must not count.
    needed = _needed_width_m(base_data)
    size_max = list(base_data["table_item"]["object"]["random_box"]["size_m"]["max"])
    size_max[2] += 0.001
    data = mutated(
        base_data,
        (("shelf", "width_m"), needed),
        (("table_item", "object", "random_box", "size_m", "max"), size_max),
    )
    assert [path_of(p) for p in load_problems(write_cell(cell_dir, data))] == ["shelf.width_m"]


def test_free_slot_with_catalog_objects(cell_dir: Path) -> None:
    # setup_b as committed: sugar 0.040 + cheez-it 0.047 + book 0.028 + charger 0.051 + keto 0.046
    # + 0.02 = 0.232 m.
    data = yaml.safe_load((CELL_DIR / "setup_b.yaml").read_text(encoding="utf-8"))
    needed = _needed_width_m(data)
    assert len(data["shelf_objects"]["objects"]) == 4 and 0.18 < needed < 0.35
    data["shelf"]["width_m"] = needed + 0.001
    assert load_cell(write_cell(cell_dir, data)) is not None
    data["shelf"]["width_m"] = needed - 0.001
    problems = load_problems(write_cell(cell_dir, data))
    assert [path_of(p) for p in problems] == ["shelf.width_m"]
    assert "cannot hold" in problems[0]


@pytest.mark.parametrize("cell_file", CELL_FILES, ids=[p.stem for p in CELL_FILES])
def test_every_real_cell_meets_the_free_slot_rule(cell_file: Path) -> None:
    data = yaml.safe_load(cell_file.read_text(encoding="utf-8"))
    assert _needed_width_m(data) <= data["shelf"]["width_m"] + 1e-9


# ---------------------------------------------------------------------------------------
# 6. Several problems at once


def test_two_schema_problems_give_two_lines(cell_dir: Path, base_data: dict[str, Any]) -> None:
    data = mutated(base_data, (("shelf", "width_m"), 0.5), (("colour",), "red"))
    problems = load_problems(write_cell(cell_dir, data))
    assert len(problems) == 2
    assert sorted(path_of(p) for p in problems) == ["colour", "shelf.width_m"]


def test_many_schema_problems_are_all_reported(cell_dir: Path, base_data: dict[str, Any]) -> None:
    data = mutated(
        base_data,
        (("shelf", "width_m"), 0.1),
        (("shelf", "colour"), "red"),
        (("cameras", 1, "name"), "Side"),
        (("skills", 0, "bounds", "h_m"), [0.08, 0.03]),
        (("skills", 2, "fallbacks"), ["pray"]),
    )
    problems = load_problems(write_cell(cell_dir, data))
    assert sorted(path_of(p) for p in problems) == sorted(
        ["shelf.width_m", "shelf.colour", "cameras[1].name", "skills[0].bounds", "skills[2].fallbacks[0]"]
    )


def test_catalog_and_path_problems_are_all_reported(cell_dir: Path, base_data: dict[str, Any]) -> None:
    data = mutated(
        base_data,
        (OBJ0, {"catalog": "banana"}),
        (("table_item", "object"), {"catalog": "book"}),
        (("demonstration",), "demos/nope.npz"),
    )
    problems = load_problems(write_cell(cell_dir, data))
    assert sorted(path_of(p) for p in problems) == [
        "demonstration",
        "shelf_objects.objects[0].catalog",
        "table_item.object.catalog",
    ]


# ---------------------------------------------------------------------------------------
# 7. Defects found while writing these tests (they fail against the code as written; see
#    the report that came with them). Not xfail on purpose.


@pytest.mark.parametrize(
    ("keys", "value"),
    [
        # A YAML block scalar (``demonstration: |``) keeps its trailing newline.
        (("demonstration",), "demos/missing.npz\n"),
        (("model",), {"kind": "ours", "checkpoints": {"sweep": "models/a\nb.pt"}}),
        (("bad\nkey",), 1),
    ],
    ids=["demonstration_with_newline", "checkpoint_with_newline", "unknown_key_with_newline"],
)
def test_problems_stay_one_line_for_values_with_newlines(
    cell_dir: Path, base_data: dict[str, Any], keys: tuple[Any, ...], value: Any
) -> None:
    problems = load_problems(write_cell(cell_dir, mutated(base_data, (keys, value))))
    assert len(problems) == 1


def test_numeric_string_width_is_rejected(cell_dir: Path, base_data: dict[str, Any]) -> None:
    # ``width_m: "0.30"`` is a string, not a number; the strict schema coerces it silently.
    problems = load_problems(write_cell(cell_dir, mutated(base_data, (("shelf", "width_m"), "0.30"))))
    assert [path_of(p) for p in problems] == ["shelf.width_m"]


def test_per_object_tilt_override_obeys_the_section_tilt_limits(
    cell_dir: Path, base_data: dict[str, Any]
) -> None:
    # The section's tilt_deg must lie within 0-60 deg; an object's override of it is unchecked.
    data = mutated(base_data, ((*OBJ0, "tilt_deg"), {"min": 70.0, "max": 90.0}))
    problems = load_problems(write_cell(cell_dir, data))
    assert [path_of(p) for p in problems] == ["shelf_objects.objects[0].tilt_deg"]


def test_zenoh_port_above_65535_is_rejected(cell_dir: Path, base_data: dict[str, Any]) -> None:
    data = mutated(base_data, (("backend",), {**ZENOH_OK, "endpoints": ["tcp/127.0.0.1:99999"]}))
    problems = load_problems(write_cell(cell_dir, data))
    assert [path_of(p) for p in problems] == ["backend.endpoints[0]"]


def test_model_compile_compiles_each_planning_model(cell_dir: Path, base_data: dict[str, Any]) -> None:
    from executive.cell.planning import load_planner_parts

    path = write_cell(cell_dir, mutated(base_data, (("model", "compile"), True)))
    _, models, _ = load_planner_parts(load_cell(path))
    assert set(models) == {"sweep", "push", "transport"}
    for model in models.values():  # torch.compile wraps lazily: nothing is compiled until a plan
        assert hasattr(model.propagate, "_torchdynamo_orig_callable")
    _, eager, _ = load_planner_parts(load_cell(BASE_CELL))
    assert not any(hasattr(model.propagate, "_torchdynamo_orig_callable") for model in eager.values())


def test_model_second_opinion_loads_that_kind_for_each_skill(
    cell_dir: Path, base_data: dict[str, Any]
) -> None:
    from executive.cell.planning import load_planner_parts

    path = write_cell(cell_dir, mutated(base_data, (("model", "second_opinion"), "ours_p16")))
    _, models, second = load_planner_parts(load_cell(path))
    assert set(second) == set(models) == {"sweep", "push", "transport"}
    for skill, model in second.items():  # the second opinion's models: 16 particles per object
        assert model.config.particles_per_object == 16 != models[skill].config.particles_per_object
    assert load_planner_parts(load_cell(path), kind="robocraft")[2] == {}  # it belongs to ours
    without = write_cell(cell_dir, mutated(base_data, (("model", "second_opinion"), None)), "without.yaml")
    assert load_planner_parts(load_cell(without))[2] == {}


@pytest.mark.parametrize(
    ("kind", "message"),
    [
        ("ours_p99", "no sweep, push, transport checkpoint of kind 'ours_p99'"),
        ("../ours", "should match pattern"),
    ],
)
def test_an_unknown_second_opinion_kind_is_one_line_naming_it(
    cell_dir: Path, base_data: dict[str, Any], kind: str, message: str
) -> None:
    problems = load_problems(write_cell(cell_dir, mutated(base_data, (("model", "second_opinion"), kind))))
    assert path_of(problems[0]) == "model.second_opinion" and message in problems[0], problems
