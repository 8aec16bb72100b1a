"""The skill registry: the three shipped primitives, and a fourth one registered by a test.

``Wave`` is a toy primitive defined here (one file's worth, as a new primitive would be):
the gripper goes to a height ``h_m`` above the item and back up; it checks how far the item
moved and passes when that is under 1 cm. Registered, a cell file may use it (after the
shipped skills, in registration order) and the tree compiles its attempt; unregistered,
the same file is refused with one line naming the known skills.
``tests/sim/test_toy_primitive_runs.py`` runs it in the simulated cell.
"""

from __future__ import annotations

import copy
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
import yaml

from executive.config.loading import ConfigError, LoadedCell, catalog_problems, load_cell, parse_data
from executive.config.schema import CellConfig
from executive.tree.compiler import compile_tree
from skills import registry
from skills.context import SkillContext
from skills.heuristics import heuristic_parameters
from skills.parameter_spaces import ParameterSpace, ParameterSpec, parameter_names
from skills.primitive import KeyPoseBatch, Primitive, PrimitiveLimits, down_wxyz, stack_poses, via
from skills.robot import GripperCommand
from skills.scene import SceneState

REPO_ROOT = Path(__file__).resolve().parents[2]
CELL_DIR = REPO_ROOT / "cell_configs"
BASE_CELL = CELL_DIR / "shelf_035.yaml"
WAVE_STEP = {"skill": "wave", "bounds": {"h_m": [0.05, 0.2]}, "max_duration_s": 8}

WAVE_UP_M = 0.10  # the second key pose: this far above the first
WAVE_MAX_MOVE_M = 0.01  # verification: the item moved less than this


class Wave(Primitive):
    """A toy primitive: above the item at height ``h_m`` over its top, then back up."""

    name = "wave"
    parameters = (ParameterSpec("h_m", 0.05, 0.2, "grip site height above the item's top"),)
    verify_label = "item moved < 1 cm"
    keeps_shelf_objects = True  # it should move nothing
    item_goal = "keep"
    specs = (
        via("above", GripperCommand.OPEN, max_speed_m_s=0.3, timeout_s=4.0),
        via("up", GripperCommand.OPEN, max_speed_m_s=0.3, timeout_s=3.0),
    )

    def key_poses(self, context: SkillContext, parameters: torch.Tensor) -> KeyPoseBatch:
        (h,) = parameters.unbind(-1)
        centre = context.item_center_in_world_m
        top = context.table_top_m + context.item_size_m[2]
        above = torch.stack([centre[0].expand_as(h), centre[1].expand_as(h), top + h], dim=-1)
        up = above + torch.tensor([0.0, 0.0, WAVE_UP_M], dtype=parameters.dtype)
        return stack_poses([above, up], [down_wxyz()[None]] * 2)

    def heuristic_values(self, context: SkillContext) -> dict[str, float]:
        return {"h_m": 0.1}

    def checks(self, before: SceneState, after: SceneState, limits: PrimitiveLimits) -> dict[str, Any]:
        start = np.array(before.object("item").position_in_world_m)
        end = np.array(after.object("item").position_in_world_m)
        return {"item_moved_m": round(float(np.linalg.norm(end - start)), 4)}

    def verify(self, checks: dict[str, Any], limits: PrimitiveLimits) -> tuple[bool, str]:
        moved = checks["item_moved_m"]
        return moved < WAVE_MAX_MOVE_M, f"item moved {moved * 1000:.1f} mm (max {WAVE_MAX_MOVE_M * 1000:g})"


def wave_cell_data(*, only_wave: bool = False) -> dict[str, Any]:
    """shelf_035.yaml as data with the wave step appended (or as its only step)."""
    data = yaml.safe_load(BASE_CELL.read_text(encoding="utf-8"))
    step = copy.deepcopy(WAVE_STEP)
    data["skills"] = [step] if only_wave else [*data["skills"], step]
    return data


def wave_cell(*, only_wave: bool = False) -> LoadedCell:
    """The wave cell, validated by the schema and the catalog rules (call with Wave registered)."""
    base = load_cell(BASE_CELL)
    config = parse_data(CellConfig, wave_cell_data(only_wave=only_wave))
    assert catalog_problems(config, base.catalog) == []
    return LoadedCell(config=config, catalog=base.catalog, path=base.path)


@pytest.fixture
def wave():
    with registry.registered(Wave()) as primitive:
        yield primitive
    assert "wave" not in registry.skill_names()


def _context() -> SkillContext:
    values = dict(
        shelf_origin_in_world_m=[0.0, -0.05, 0.81],
        shelf_yaw_rad=0.0,
        shelf_width_m=0.35,
        shelf_depth_m=0.25,
        lean_sign=1.0,
        tallest_top_m=0.27,
        stack_thickness_m=0.12,
        free_start_m=0.09,
        free_end_m=0.175,
        item_center_in_world_m=[-0.28, 0.02, 0.82],
        item_yaw_rad=0.02,
        item_size_m=[0.16, 0.26, 0.04],
        table_top_m=0.8,
        table_edge_y_m=0.15,
        hang_length_m=0.23,
    )
    return SkillContext(**{k: torch.tensor(v, dtype=torch.float64) for k, v in values.items()})


def test_the_shipped_primitives_are_registered_in_the_cell_order():
    assert registry.skill_names() == ("sweep", "push", "transport")
    assert [spec.name for spec in registry.parameter_specs("push")] == ["x_m", "y_m", "d_m"]
    assert parameter_names("transport") == ("y_m", "h_m", "d_m", "theta_deg")
    assert registry.primitive("transport").collection_prerequisites == ("push",)
    with pytest.raises(KeyError, match="unknown skill 'fly' .known skills: sweep, push, transport"):
        registry.primitive("fly")


def test_registering_refuses_a_taken_name_and_unknown_prerequisites():
    with pytest.raises(ValueError, match="already registered"):
        registry.register(registry.primitive("push"))

    class Late(Wave):
        name = "late"
        collection_prerequisites = ("wave",)

    with pytest.raises(ValueError, match="not registered before it"):
        registry.register(Late())
    assert registry.skill_names() == ("sweep", "push", "transport")


def test_the_toy_primitive_has_key_poses_a_heuristic_and_a_verdict(wave):
    space = ParameterSpace.from_bounds("wave", {"h_m": (0.05, 0.2)})
    context = _context()
    assert heuristic_parameters("wave", context, space) == {"h_m": 0.1}
    goal = wave.motion_goal(context, {"h_m": 0.1}, space.names, timeout_s=8.0)
    assert [pose.label for pose in goal.key_poses] == ["above", "up"]
    np.testing.assert_allclose(goal.key_poses[0].position_in_world_m, (-0.28, 0.02, 0.94), atol=1e-12)
    np.testing.assert_allclose(goal.key_poses[1].position_in_world_m, (-0.28, 0.02, 1.04), atol=1e-12)
    limits = PrimitiveLimits(max_tilt_deg=10.0, in_shelf_margin_m=0.01, table_edge_y_m=0.15)
    assert wave.verify({"item_moved_m": 0.004}, limits) == (True, "item moved 4.0 mm (max 10)")
    assert wave.verify({"item_moved_m": 0.02}, limits)[0] is False


def test_a_cell_with_the_registered_toy_step_validates_and_compiles(wave):
    cell = wave_cell()
    assert [step.skill for step in cell.config.skills] == ["sweep", "push", "transport", "wave"]
    root = compile_tree(cell.config, mode="heuristic")
    names = [node.name for node in root.iterate()]
    for name in (
        "wave",
        "wave attempt",
        "wave begin",
        "wave: perceive",
        "wave: plan wave [heuristic]",
        "wave: execute wave (<= 8 s)",
        "wave: verify wave (item moved < 1 cm)",
        "wave failed",
    ):
        assert name in names
    assert names.index("wave attempt") > names.index("transport failed")


def test_the_toy_step_must_come_after_the_shipped_ones(wave):
    data = wave_cell_data()
    data["skills"].insert(0, data["skills"].pop())
    with pytest.raises(ValueError, match="skills must keep the order sweep, push, transport, wave"):
        parse_data(CellConfig, data)


def test_without_the_toy_primitive_the_cell_is_refused_in_one_line(tmp_path):
    (tmp_path / "catalog").mkdir()
    shutil.copyfile(CELL_DIR / "catalog" / "objects.yaml", tmp_path / "catalog" / "objects.yaml")
    shutil.copytree(CELL_DIR / "demos", tmp_path / "demos")
    path = tmp_path / "cell.yaml"
    path.write_text(yaml.safe_dump(wave_cell_data(), sort_keys=False), encoding="utf-8")
    with pytest.raises(ConfigError) as raised:
        load_cell(path)
    assert raised.value.problems == [
        "skills[3].skill: must be one of the registered skills sweep, push, transport (got 'wave')"
    ]
