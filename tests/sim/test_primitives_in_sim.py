"""The primitives really work in the simulated cell (heuristic parameters, fixed seeds).

One sweep -> push -> transport chain per seed of shelf_035.yaml; each skill is judged by
what it is for. Thresholds: sweep lowers the mean tilt in at least 8 of 10,
push leaves the grasp's overhang (REQUIRED_OVERHANG_M) in at least 9, transport releases the
item inside the shelf and upright in at least 7. Measured when written: 10, 10 and 10 of 10.
"""

import pytest

from executive.backends.sim.cell import SimCell
from executive.backends.sim.robot import SimRobot
from executive.cell.skills import CellSkills
from executive.config.loading import load_cell
from skills.context import REQUIRED_OVERHANG_M
from skills.execution import ExecutionState

SEEDS = range(10)


@pytest.fixture(scope="module")
def chains():
    cell = load_cell("cell_configs/shelf_035.yaml")
    sim = SimCell(cell, SEEDS[0])
    results = []
    try:
        for seed in SEEDS:
            sim.reset(seed)
            skills = CellSkills(cell, SimRobot(sim), sim.state)
            outcomes = {}
            for skill in ("sweep", "push", "transport"):
                outcomes[skill] = skills.execute(skill, skills.heuristic(skill))
            results.append(outcomes)
    finally:
        sim.close()
    return results


def test_sweep_lowers_the_mean_tilt(chains):
    lowered = [
        c["sweep"].state is ExecutionState.SUCCEEDED and c["sweep"].checks["reduced_tilt"] for c in chains
    ]
    assert sum(lowered) >= 8, [c["sweep"].checks for c in chains]


def test_push_leaves_a_graspable_overhang(chains):
    overhangs = [c["push"].checks["overhang_m"] for c in chains]
    assert sum(o >= REQUIRED_OVERHANG_M for o in overhangs) >= 9, overhangs


def test_transport_releases_the_item_inside_and_upright(chains):
    stowed = [
        c["transport"].state is ExecutionState.SUCCEEDED and c["transport"].checks["stowed"] for c in chains
    ]
    assert sum(stowed) >= 7, [(c["transport"].reason, c["transport"].checks) for c in chains]


def test_transport_grasps_by_contact_only(chains):
    # No weld or attachment: the model has no equality constraints at all.
    cell = load_cell("cell_configs/shelf_035.yaml")
    with SimCell(cell, 0) as sim:
        assert sim.model.neq == 0


def test_every_primitive_stays_within_its_time_limit(chains):
    limits = {
        step.skill: step.max_duration_s for step in load_cell("cell_configs/shelf_035.yaml").config.skills
    }
    for chain in chains:
        for skill, outcome in chain.items():
            assert outcome.robot_time_s <= limits[skill] + 0.1, (skill, outcome.robot_time_s)
