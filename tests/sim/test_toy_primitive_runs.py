"""A primitive registered at run time runs in the simulated cell through the compiled tree.

The toy ``Wave`` of ``tests/unit/test_skill_registry.py`` (above the item, then back up) is
the only step of shelf_035.yaml here, with heuristic parameters.
"""

from executive.cell.run import RunOptions, run_tree_trials
from skills import registry
from tests.unit.test_skill_registry import Wave, wave_cell


def test_the_toy_primitive_runs_and_its_checks_reach_the_report():
    with registry.registered(Wave()):
        cell = wave_cell(only_wave=True)
        [report] = run_tree_trials(cell, [0], RunOptions(heuristic=True))
    [step] = report["steps"]
    assert step["skill"] == "wave"
    assert step["status"] == "succeeded", step
    assert step["params"] == {"h_m": 0.1}
    assert step["parameter_source"] == "heuristic"
    assert set(step["checks"]) == {"item_moved_m"}
    assert step["checks"]["item_moved_m"] < 0.01
