"""``bench control``'s summary: each plan's decision is counted per skill and printed."""

from __future__ import annotations

import dataclasses

import torch

from executive.cell.control_benchmark import TrialResult, markdown, summarise
from models.planning.planner import Plan


def _plan(*, kept_prior: bool = False, vetoed: bool = False) -> Plan:
    return Plan(
        parameters={},
        cost=0.0,
        predicted_particles=torch.zeros(1, 1, 3),
        predicted_error_mm=0.0,
        evaluated=1,
        plan_time_s=0.1,
        optimiser="cem",
        history=(),
        kept_prior=kept_prior,
        vetoed=vetoed,
    )


def test_a_plan_is_planned_kept_or_vetoed():
    assert _plan().decision == "planned"
    assert _plan(kept_prior=True).decision == "kept"
    # A veto keeps the prior too; it is reported as the veto.
    assert _plan(kept_prior=True, vetoed=True).decision == "vetoed"


def test_the_summary_counts_each_skills_decisions_and_the_table_shows_them():
    def trial(seed, decisions):
        return TrialResult(
            "shelf_035", "ours", seed, True, True, 1.0, 1.0, 1.0,
            plan_time_s=dict.fromkeys(decisions, 1.0), decisions=decisions,
        )  # fmt: skip

    rows = [
        trial(0, {"sweep": "kept", "push": "vetoed"}),
        trial(1, {"sweep": "kept", "push": "planned"}),
        trial(2, {"sweep": "planned"}),  # push not run
    ]
    row = summarise(rows)["shelf_035/ours"]
    assert row["decisions"] == {"sweep": {"planned": 1, "kept": 2}, "push": {"planned": 1, "vetoed": 1}}
    assert "sweep 1 planned / 2 kept, push 1 planned / 1 vetoed" in markdown(summarise(rows))


def test_ours_rs_is_the_papers_planner_without_the_cells_safeguards():
    from executive.cell.control_benchmark import _method_cell
    from executive.config.loading import load_cell

    cell = load_cell("cell_configs/shelf_035.yaml")
    model = cell.config.model.model_copy(update={"ensemble": ["ours_e1"]})
    cell = dataclasses.replace(cell, config=cell.config.model_copy(update={"model": model}))
    config = _method_cell(cell, "ours_rs", ("sweep", "push", "transport"), None).config
    assert (config.model.kind, config.model.second_opinion, config.model.ensemble) == ("ours", None, [])
    planner = config.planner
    assert (planner.prior, planner.trust_margin, planner.optimizer, planner.cost) == (
        "none", "none", "random_shooting", "keyframe",
    )  # fmt: skip
    assert planner.samples == cell.config.planner.samples  # the same budget as ours
    assert _method_cell(cell, "ours", ("sweep", "push", "transport"), None).config.model.ensemble == [
        "ours_e1"
    ]


def test_table_2_prints_the_papers_mse_column_beside_mm2():
    from executive.cell.control_benchmark import table2_markdown

    rows = [
        TrialResult("shelf_035", "sac", seed, False, False, mse, 30.0, 40.0)
        for seed, mse in ((0, 1000.0), (1, 3000.0))
    ]
    text = table2_markdown(summarise(rows))
    assert (
        "| shelf_035 | sac | 2 | 2000 ± 1000 | 2.000 ± 1.000 | 30.0 ± 0.0 | 40.0 ± 0.0 | 0.00 | 0.00 |"
        in text
    )
