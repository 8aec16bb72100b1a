"""``bench control``'s summary: each plan's decision is counted per skill and printed."""

from __future__ import annotations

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
