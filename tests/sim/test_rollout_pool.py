"""Rollout worker processes score candidates exactly as the planning process does.

A real scene (shelf_035, seed 0) and the shipped planning models; two real worker
processes. The pool is worth having only if it changes a plan's time and nothing else, so
every comparison here is bit for bit (``torch.equal``), and a failing worker must leave the
plan to go on in-process with the same result.
"""

from __future__ import annotations

import logging
import time

import pytest
import torch

from executive.backends.sim.cell import SimCell
from executive.backends.sim.robot import SimRobot
from executive.cell.control_benchmark import demonstration_for
from executive.cell.planning import SkillPlanner, default_checkpoint
from executive.cell.skills import CellSkills
from executive.config.loading import load_cell
from models.dynamics.training import load_planning_model
from models.planning.costs import candidate_costs
from models.planning.optimisers import DESCENT_GROUP, Budget
from models.planning.planner import plan
from models.planning.rollout_pool import RolloutPool, RolloutPoolError

CELL = "cell_configs/shelf_035.yaml"


@pytest.fixture(scope="module")
def problems():
    """(model, problem) of push and of transport (whose first key poses every candidate shares)."""
    cell = load_cell(CELL)
    demonstration = demonstration_for(("sweep", "push", "transport"))
    with SimCell(cell, 0) as sim:
        skills = CellSkills(cell, SimRobot(sim), sim.state)
        scene = sim.state()
        out = {}
        for skill in ("push", "transport"):
            model = load_planning_model(default_checkpoint(skill, "ours"))
            out[skill] = (
                model,
                SkillPlanner(cell, skills, demonstration, {skill: model}).problem(skill, scene).problem,
            )
    return out


@pytest.fixture()
def pool():
    with RolloutPool(2) as pool:
        yield pool


def _candidates(problem, count: int, seed: int) -> torch.Tensor:
    generator = torch.Generator().manual_seed(seed)
    return torch.rand(count, len(problem.space.names), generator=generator, dtype=torch.float64) * 2 - 1


def test_a_pool_scores_candidates_bit_for_bit_as_the_planning_process(problems, pool):
    for seed, skill in enumerate(("push", "transport", "push")):  # back to a model the workers hold
        model, problem = problems[skill]
        for count in (37, 1):  # an odd split, and fewer candidates than workers
            candidates = _candidates(problem, count, seed)
            with torch.no_grad():
                expected = candidate_costs(model, problem, candidates)
            assert torch.equal(pool.costs(model, problem, candidates), expected), (skill, count)
    assert pool.workers == 2 and not pool.closed


@pytest.mark.parametrize(
    ("optimiser", "step_rule"),
    [
        ("cem", "line_search"),
        ("random_shooting", "line_search"),
        ("gradient_descent", "line_search"),
        ("gradient_descent", "adam"),
    ],
)
def test_a_plan_on_a_pool_is_the_plan_without_one(problems, pool, optimiser, step_rule):
    """Gradient descent too: its starts are split between the workers, each share descended
    in its worker (7 starts: an odd split; 96 random candidates, then 3 steps: Adam's, or
    a line search's one round, a gradient and 2 points)."""
    model, problem = problems["transport"]
    budget = Budget(samples=120, iterations=3, starts=7, time_limit_s=600, step_rule=step_rule)
    alone = plan(model, problem, optimiser=optimiser, budget=budget, seed=5)
    pooled = plan(model, problem, optimiser=optimiser, budget=budget, seed=5, pool=pool)
    assert pooled.parameters == alone.parameters
    assert pooled.history == alone.history and pooled.cost == alone.cost
    assert torch.equal(pooled.predicted_particles, alone.predicted_particles)


@pytest.mark.parametrize("optimiser", ["cem", "gradient_descent"])
def test_a_dead_worker_closes_the_pool_and_the_plan_goes_on_in_process(problems, pool, caplog, optimiser):
    model, problem = problems["push"]
    budget = Budget(samples=60, iterations=2, starts=4, time_limit_s=600)
    pool.wait_ready()
    pool._processes[1].kill()  # as the kernel's OOM killer would
    pool._processes[1].join()
    with caplog.at_level(logging.WARNING, logger="models.planning.planner"):
        pooled = plan(model, problem, optimiser=optimiser, budget=budget, seed=2, pool=pool)
    assert pool.closed and "rollout worker 1 exited" in pool.broken
    assert any("rollout worker 1 exited" in record.getMessage() for record in caplog.records)
    assert pooled.parameters == plan(model, problem, optimiser=optimiser, budget=budget, seed=2).parameters
    with pytest.raises(RolloutPoolError, match="closed"):
        pool.costs(model, problem, _candidates(problem, 4, 0))
    assert not any(process.is_alive() for process in pool._processes)


def test_a_worker_error_names_the_worker_and_the_error_and_closes_the_pool(problems, pool):
    model, problem = problems["push"]
    wrong_width = torch.zeros(4, len(problem.space.names) + 2, dtype=torch.float64)
    with pytest.raises(RolloutPoolError, match=r"rollout worker 0 failed: \w+Error"):
        pool.costs(model, problem, wrong_width)
    assert pool.closed
    assert not any(process.is_alive() for process in pool._processes)


def test_a_compiled_model_stays_in_the_planning_process(problems):
    model = load_planning_model(default_checkpoint("push", "ours"))
    assert RolloutPool.accepts(model)
    model.compile_propagation()  # compiles lazily: nothing runs here
    assert not RolloutPool.accepts(model)


@pytest.mark.parametrize("optimiser", ["random_shooting", "cem", "gradient_descent"])
def test_a_plan_takes_its_priors_cost_from_the_first_batch_exactly(problems, pool, optimiser, monkeypatch):
    import models.planning.planner as planner_module
    from models.planning.optimisers import Prior

    model, problem = problems["transport"]
    centre = torch.tensor([0.2, -0.4, 0.1, 0.0], dtype=torch.float64)
    prior = Prior(centre=centre, fraction=0.5, spread=0.15, margin=1.0)  # a huge margin: kept
    budget = Budget(samples=64, iterations=2, starts=4, time_limit_s=600)
    with torch.no_grad():
        expected = float(candidate_costs(model, problem, centre[None])[0])
    calls = []
    real = planner_module.candidate_costs
    monkeypatch.setattr(
        planner_module, "candidate_costs", lambda *a, **k: calls.append(len(a[2])) or real(*a, **k)
    )
    on_pool = plan(model, problem, optimiser=optimiser, budget=budget, seed=1, prior=prior, pool=pool)
    in_process = plan(model, problem, optimiser=optimiser, budget=budget, seed=1, prior=prior)
    assert on_pool.prior_cost == in_process.prior_cost == expected
    assert on_pool.kept_prior and on_pool.parameters == in_process.parameters
    assert calls.count(1) == 0  # the prior was never scored again on its own
    assert torch.equal(on_pool.predicted_particles, in_process.predicted_particles)


def test_a_worker_dying_in_the_descent_leaves_it_to_the_planning_process(problems, pool, caplog, monkeypatch):
    """The random batch is scored on the healthy pool; worker 1 dies as the Adam steps are
    sent: the steps run in this process instead, and the plan is the same. Two descent
    groups of starts, so that worker 1 has one."""
    model, problem = problems["push"]
    budget = Budget(samples=10 * DESCENT_GROUP, starts=2 * DESCENT_GROUP, time_limit_s=600)
    descend = pool.descend

    def dying(*args, **kwargs):
        pool._processes[1].kill()
        pool._processes[1].join()
        return descend(*args, **kwargs)

    monkeypatch.setattr(pool, "descend", dying)
    with caplog.at_level(logging.WARNING, logger="models.planning.planner"):
        pooled = plan(model, problem, optimiser="gradient_descent", budget=budget, seed=3, pool=pool)
    assert pool.closed and "rollout worker 1" in pool.broken
    assert any("descending in the planning process" in record.getMessage() for record in caplog.records)
    alone = plan(model, problem, optimiser="gradient_descent", budget=budget, seed=3)
    assert pooled.parameters == alone.parameters and pooled.history == alone.history


def test_a_descent_may_take_longer_than_one_batch_reply(problems):
    """A worker's share of a descent is one reply that takes many batches' time: it is
    allowed the time left on top of ``reply_timeout_s`` (here 30 Adam steps against 0.5 s)."""
    model, problem = problems["push"]
    starts = _candidates(problem, 4, 7)
    with RolloutPool(2) as pool:  # started and warmed with the default timeout
        pool.costs(model, problem, starts)
        pool.reply_timeout_s = 0.5
        started = time.perf_counter()
        # Adam: 29 gradients (the line search would take 5 and finish within the 0.5 s).
        descent = pool.descend(model, problem, starts, 30, 0.05, 600.0, step_rule="adam")
        elapsed = time.perf_counter() - started
        assert not pool.closed, pool.broken
    assert descent.costs.shape == (30, 4) and descent.points.shape == (30, 4, len(problem.space.names))
    if elapsed < 0.5:
        pytest.skip("the descent took less than one reply's timeout: nothing shown")
