"""Planned push and transport beat random parameters on shelf_035 (fails if planning breaks).

Ten fixed seeds; each runs the 2-skill chain (push, then transport) twice from the same
scene: once with parameters planned by the shipped ``ours`` models against the 2-skill
demonstration (a reduced sample budget, so the test stays short), once with parameters
drawn uniformly within the cell's bounds. Success is the item's part of the cell's success
check (inside the shelf, upright): the 2-skill set never straightens the shelf objects.

The planner runs without its heuristic prior (``prior="none"``): with it, the heuristic is
the first candidate, and a broken model that scores every candidate alike would still pass.
That comparison is marked ``slow`` (``benchmarks/slow_tests.py`` runs it); the other tests
here are quick checks of the planner's trust margin and second opinion.
"""

import numpy as np
import pytest
import torch

from executive.backends.sim.cell import SimCell
from executive.backends.sim.robot import SimRobot
from executive.cell.control_benchmark import demonstration_for
from executive.cell.planning import SkillPlanner, load_planner_parts
from executive.cell.skills import CellSkills
from executive.config.loading import load_cell
from executive.success_check import check_success

SEEDS = list(range(100, 110))  # not the demonstration's seed 0
SAMPLES = 64


def _item_stowed(cell, sim) -> bool:
    verdict = check_success(
        sim.state(),
        max_tilt_deg=cell.config.success.max_tilt_deg,
        in_shelf_margin_m=cell.config.success.in_shelf_margin_m,
    )
    return next(v for v in verdict.objects if v.name == "item").success


def _chain(cell, sim, choose) -> bool:
    skills = CellSkills(cell, SimRobot(sim), sim.state)
    for skill in ("push", "transport"):
        outcome = skills.execute(skill, choose(skills, skill))
        if outcome.state.value != "succeeded":
            return False
    return _item_stowed(cell, sim)


@pytest.mark.slow  # 2-3 min: 20 simulated push+transport chains (benchmarks/slow_tests.py runs it)
def test_planned_push_and_transport_beat_random_parameters_by_30_points():
    cell = load_cell("cell_configs/shelf_035.yaml")
    demonstration = demonstration_for(("push", "transport"))
    models = load_planner_parts(cell)[1]
    scale = SAMPLES / cell.config.planner.samples
    rng = np.random.default_rng(0)
    planned, random = [], []
    with SimCell(cell, SEEDS[0]) as sim:
        for seed in SEEDS:
            sim.reset(seed)

            def plan(skills, skill, seed=seed):
                planner = SkillPlanner(cell, skills, demonstration, models)
                return planner.plan(skill, sim.state(), scale=scale, seed=seed, prior="none")[0].parameters

            planned.append(_chain(cell, sim, plan))
            sim.reset(seed)

            def draw(skills, skill):
                return {name: float(rng.uniform(low, high)) for name, low, high in skills.space(skill).bounds}

            random.append(_chain(cell, sim, draw))
    print(f"planned {sum(planned)}/10, random {sum(random)}/10")
    assert sum(planned) - sum(random) >= 3, (planned, random)


def test_the_trust_margin_keeps_the_heuristic_unless_the_predicted_gain_exceeds_it():
    """A margin larger than any cost keeps the prior; margin 0 takes the best prediction."""
    import dataclasses

    from models.planning.optimisers import Budget
    from models.planning.planner import plan

    cell = load_cell("cell_configs/shelf_035.yaml")
    demonstration = demonstration_for(("push", "transport"))
    models = load_planner_parts(cell)[1]
    with SimCell(cell, SEEDS[0]) as sim:
        skills = CellSkills(cell, SimRobot(sim), sim.state)
        planner = SkillPlanner(cell, skills, demonstration, models)
        parts = planner.problem("push", sim.state())
        prior = planner.prior(parts)
        assert prior is not None and prior.margin == pytest.approx(3 * models["push"].test_mse_mm2 * 1e-6)
        budget = Budget(samples=48, time_limit_s=60.0)
        free = plan(models["push"], parts.problem, optimiser="random_shooting", budget=budget,
                    prior=dataclasses.replace(prior, margin=0.0))  # fmt: skip
        strict = plan(models["push"], parts.problem, optimiser="random_shooting", budget=budget,
                      prior=dataclasses.replace(prior, margin=1.0))  # fmt: skip
    assert strict.kept_prior and strict.cost == pytest.approx(strict.prior_cost)
    centre = parts.problem.space.to_physical(prior.centre)
    assert [strict.parameters[n] for n in parts.problem.space.names] == pytest.approx(centre.tolist())
    assert free.cost <= free.prior_cost  # the prior was evaluated; the best is no worse


def test_a_second_opinion_that_does_not_confirm_the_gain_keeps_the_heuristic():
    """The second model sees the same problem at its own particle count; a margin it cannot
    meet vetoes the plan (the prior is kept), one it always meets changes nothing."""
    import dataclasses

    from executive.cell.planning import default_checkpoint
    from models.dynamics.training import load_model
    from models.planning.costs import candidate_costs
    from models.planning.optimisers import Budget
    from models.planning.planner import plan

    cell = load_cell("cell_configs/shelf_035.yaml")
    demonstration = demonstration_for(("push", "transport"))
    models = load_planner_parts(cell)[1]
    second = load_model(default_checkpoint("push", "ours_p16"))
    with SimCell(cell, SEEDS[0]) as sim:
        skills = CellSkills(cell, SimRobot(sim), sim.state)
        planner = SkillPlanner(cell, skills, demonstration, models, {"push": second})
        scene = sim.state()
        parts = planner.problem("push", scene)
        opinion = planner.second_opinion(parts, scene)
    assert opinion is not None and opinion.model is second
    assert (
        opinion.problem.scene.object_particles.shape[1] == 16 != parts.problem.scene.object_particles.shape[1]
    )
    assert opinion.margin == pytest.approx(
        3 * second.test_mse_mm2 * 1e-6
    )  # per particle, summed over x, y, z
    prior = dataclasses.replace(planner.prior(parts), margin=0.0)
    budget = Budget(samples=48, time_limit_s=60.0)

    def planned(margin):
        return plan(models["push"], parts.problem, optimiser="random_shooting", budget=budget, prior=prior,
                    second_opinion=dataclasses.replace(opinion, margin=margin))  # fmt: skip

    trusting, vetoing = planned(-1.0), planned(1.0)
    assert not trusting.kept_prior and not trusting.vetoed  # the model's best beat the heuristic
    chosen = torch.tensor([[trusting.parameters[n] for n in parts.problem.space.names]], dtype=torch.float64)
    pair = torch.cat([parts.problem.space.to_normalised(chosen), prior.centre[None]])
    with torch.no_grad():
        costs = candidate_costs(second, opinion.problem, pair)
    assert trusting.second_opinion_gain == pytest.approx(float(costs[1] - costs[0]), rel=1e-4, abs=1e-9)
    assert vetoing.vetoed and vetoing.kept_prior and vetoing.cost == pytest.approx(vetoing.prior_cost)
    centre = parts.problem.space.to_physical(prior.centre)
    assert [vetoing.parameters[n] for n in parts.problem.space.names] == pytest.approx(centre.tolist())


def test_an_ensemble_rescores_the_best_candidates_and_overrides_only_when_its_members_agree():
    """Members identical to the model change nothing (spread 0: the best wins if it gains at
    all); a different member's costs enter the mean and the spread, and its disagreement can
    keep the prior."""
    import dataclasses

    from executive.cell.planning import default_checkpoint
    from models.dynamics.training import load_model
    from models.planning.costs import candidate_costs
    from models.planning.optimisers import Budget
    from models.planning.planner import Ensemble, plan

    cell = load_cell("cell_configs/shelf_035.yaml")
    demonstration = demonstration_for(("push", "transport"))
    models = load_planner_parts(cell)[1]
    other = load_model(default_checkpoint("push", "ours_p16"))
    with SimCell(cell, SEEDS[0]) as sim:
        skills = CellSkills(cell, SimRobot(sim), sim.state)
        scene = sim.state()
        planner = SkillPlanner(
            cell, skills, demonstration, models, ensembles={"push": [models["push"], other]}
        )
        parts = planner.problem("push", scene)
        ensemble = planner.ensemble(parts, scene)
    assert ensemble is not None and [m for m, _ in ensemble.members] == [models["push"], other]
    prior = dataclasses.replace(planner.prior(parts), margin=0.0)
    budget = Budget(samples=48, time_limit_s=60.0)

    def planned(members, spread_weight=1.0):
        chosen = None if members is None else Ensemble(members, top_k=8, spread_weight=spread_weight)
        return plan(models["push"], parts.problem, optimiser="random_shooting", budget=budget, prior=prior,
                    ensemble=chosen)  # fmt: skip

    alone, twin = planned(None), planned((ensemble.members[0],))
    assert twin.ensemble_size == 2 and twin.ensemble_spread == pytest.approx(0.0, abs=1e-9)
    assert twin.parameters == pytest.approx(alone.parameters)
    assert twin.kept_prior == (twin.ensemble_gain <= 0)  # the best is the prior itself, or it gains
    mixed = planned(ensemble.members, spread_weight=0.0)  # spread 0: the mean decides
    assert mixed.ensemble_size == 3
    names = parts.problem.space.names
    pair = parts.problem.space.to_normalised(
        torch.tensor([[mixed.parameters[n] for n in names]], dtype=torch.float64)
    )
    pair = torch.cat([pair, prior.centre[None]])
    with torch.no_grad():
        costs = torch.stack(
            [
                candidate_costs(m, p, pair).double()
                for m, p in ((models["push"], parts.problem), *ensemble.members)
            ]
        )
    if not mixed.kept_prior:
        assert mixed.ensemble_gain == pytest.approx(
            float((costs[:, 1] - costs[:, 0]).mean()), rel=1e-4, abs=1e-9
        )
        assert mixed.ensemble_gain > 0
    cautious = planned(ensemble.members, spread_weight=1e6)  # any disagreement keeps the prior
    assert cautious.kept_prior
