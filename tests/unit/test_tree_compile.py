"""The compiler: every cell file compiles, and the tree has the shape its YAML asks for."""

import shutil
from pathlib import Path

import py_trees
import pytest
import yaml

from executive.config.loading import ConfigError, load_cell
from executive.tree import compile_tree
from executive.tree.cell_leaves import StepFailed, StopForOperator, VerifyCell
from executive.tree.skill_leaves import ExecuteSkill, PlanSkill
from tests.cli_helpers import run_executive
from tests.unit.tree_fakes import PUSH_BOUNDS, cell_config, node

ROOT = Path(__file__).resolve().parents[2]
CELL_FILES = sorted((ROOT / "cell_configs").glob("*.yaml"))


@pytest.mark.parametrize("path", CELL_FILES, ids=[p.stem for p in CELL_FILES])
@pytest.mark.parametrize("mode", ["planned", "heuristic"])
def test_every_cell_file_compiles(path, mode):
    config = load_cell(path).config
    root = compile_tree(config, mode=mode)
    guards, skills = root.children[:2], root.children[2]
    assert [g.name for g in guards] == ["guard: robot fault", "guard: workspace"]
    assert [c.name for c in skills.children] == [*(s.skill for s in config.skills), "verify cell"]
    assert isinstance(skills.children[-1], VerifyCell)
    for step, subtree in zip(config.skills, skills.children):
        attempt = subtree.children[0]
        if step.retry:
            assert isinstance(attempt, py_trees.decorators.Retry) and attempt.num_failures == step.retry + 1
        assert isinstance(subtree.children[-1], StepFailed)
    sources = {leaf.request.source for leaf in root.iterate() if isinstance(leaf, PlanSkill)}
    assert sources == ({"heuristic"} if mode == "heuristic" else {"planner", "heuristic"})


def test_shelf_035_transport_fallbacks_compile_in_order():
    config = load_cell(ROOT / "cell_configs" / "shelf_035.yaml").config
    transport = node(compile_tree(config), "transport")
    assert [child.name for child in transport.children] == [
        "transport retry x1",
        "transport fallback 1: sweep, then transport again",
        "transport fallback 2: replan",
        "transport fallback 3: operator",
        "transport failed",
    ]
    sweep_then_transport = transport.children[1]
    skills = [leaf.request.skill for leaf in sweep_then_transport.children if isinstance(leaf, ExecuteSkill)]
    assert skills == ["sweep", "transport"]
    replan = next(leaf for leaf in transport.children[2].children if isinstance(leaf, PlanSkill))
    assert replan.request.budget.samples == 4 * config.planner.samples
    assert replan.request.budget.time_limit_s == 4 * config.planner.time_limit_s
    assert replan.request.budget.prior == config.planner.prior == "heuristic"  # the prior is kept
    assert isinstance(transport.children[3], StopForOperator)


def test_skill_fallback_overrides_bounds_and_budget():
    config = cell_config(
        [
            {
                "skill": "push",
                "bounds": PUSH_BOUNDS,
                "max_duration_s": 10,
                "fallbacks": [
                    {
                        "skill": "push",
                        "bounds": {"d_m": [0.05, 0.06]},
                        "planner": {"samples": 50, "prior": "none"},
                    }
                ],
            }
        ]
    )
    fallback = node(compile_tree(config), "push fallback 1: push")
    plan = next(leaf for leaf in fallback.children if isinstance(leaf, PlanSkill))
    assert plan.request.bounds_dict() == {"x_m": (-0.05, 0.05), "y_m": (-0.2, -0.1), "d_m": (0.05, 0.06)}
    assert plan.request.budget.samples == 50 and plan.request.budget.optimizer == "random_shooting"
    assert plan.request.budget.prior == "none" and plan.request.budget.prior_fraction == 0.5


def test_a_fallback_outside_the_vocabulary_is_rejected_at_validate_with_its_path(tmp_path):
    data = yaml.safe_load((ROOT / "cell_configs" / "shelf_035.yaml").read_text())
    data["skills"][2]["fallbacks"] = [{"skill": "sweep"}, "pray"]
    data.pop("demonstration")
    (tmp_path / "catalog").mkdir()
    shutil.copy(ROOT / "cell_configs" / "catalog" / "objects.yaml", tmp_path / "catalog" / "objects.yaml")
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as raised:
        load_cell(tmp_path / "bad.yaml")
    assert any(line.startswith("skills[2].fallbacks[1]") for line in raised.value.problems), (
        raised.value.problems
    )


def test_tree_command_prints_ascii_and_dot():
    ascii_tree = run_executive("tree", "cell_configs/shelf_035.yaml")
    assert ascii_tree.returncode == 0, ascii_tree.stderr
    assert "transport fallback 1: sweep, then transport again" in ascii_tree.stdout
    dot = run_executive("tree", "cell_configs/shelf_035.yaml", "--format", "dot", "--heuristic")
    assert dot.returncode == 0 and dot.stdout.lstrip().startswith("digraph")
    png = run_executive("tree", "cell_configs/shelf_035.yaml", "--format", "png", "--out", "/tmp/never.png")
    if shutil.which("dot") is None:
        assert png.returncode == 2 and len(png.stderr.strip().splitlines()) == 1
        assert "Graphviz" in png.stderr
    else:
        assert png.returncode == 0
