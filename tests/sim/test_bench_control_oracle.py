"""``bench control``'s oracle on the tree: it re-scores the GNN's best candidates in the
simulator from one snapshot, executes its pick through the cell's tree and reports it."""

import math

from executive.cell.control_benchmark import run_control
from executive.config.loading import load_cell


def test_the_oracle_plans_through_the_tree_and_reports_its_pick():
    cell = load_cell("cell_configs/shelf_035.yaml")
    lines = []
    (trial,) = run_control(
        [cell], ["oracle"], {"shelf_035": [0]}, oracle_candidates=2, budget_scale=0.1, progress=lines.append
    )
    assert trial.method == "oracle" and trial.seed == 0
    assert trial.decisions["sweep"] == "oracle"
    assert set(trial.statuses) == {"sweep", "push", "transport"}
    assert trial.statuses["sweep"] in ("succeeded", "failed")
    assert math.isfinite(trial.mse_mm2) and trial.mse_mm2 > 0
    assert lines and "shelf_035 oracle seed 0" in lines[0]
