"""Each optimiser finds the known optimum of a synthetic cost within its budget."""

import pytest
import torch

from models.planning.optimisers import (
    DESCENT_GROUP,
    OPTIMISERS,
    Budget,
    Prior,
    adam_descent,
    line_search_descent,
    optimise,
    random_candidates,
)

OPTIMUM = torch.tensor([0.3, -0.5, 0.7, 0.1], dtype=torch.float64)


def quadratic(u: torch.Tensor) -> torch.Tensor:
    return ((u - OPTIMUM) ** 2).sum(-1)


@pytest.mark.parametrize(
    ("name", "tolerance", "step_rule"),
    [
        ("random_shooting", 0.35, "line_search"),
        ("cem", 0.05, "line_search"),
        ("gradient_descent", 0.02, "line_search"),
        ("gradient_descent", 0.02, "adam"),
    ],
)
def test_optimiser_finds_the_optimum(name, tolerance, step_rule):
    budget = Budget(samples=2000, iterations=8, starts=8, learning_rate=0.05, step_rule=step_rule)
    result = optimise(name, quadratic, 4, budget, torch.Generator().manual_seed(0))
    assert float((result.parameters - OPTIMUM).norm()) < tolerance
    assert result.evaluated <= budget.samples
    assert result.cost == pytest.approx(float(quadratic(result.parameters[None])[0]), rel=1e-6)
    assert all(later <= earlier for earlier, later in zip(result.history, result.history[1:]))


def test_cem_and_gradient_descent_beat_random_shooting_on_the_same_budget():
    budget = Budget(samples=500, iterations=5, starts=8)
    costs = {
        name: optimise(name, quadratic, 4, budget, torch.Generator().manual_seed(1)).cost
        for name in OPTIMISERS
    }
    assert costs["cem"] < costs["random_shooting"]
    assert costs["gradient_descent"] < costs["random_shooting"]


@pytest.mark.parametrize(
    ("share", "random_batch", "steps", "step_rule", "descent_calls"),
    [
        # Adam: a gradient at every step but the last, which only scores its points (the
        # update after it would never be scored).
        (0.5, 500, 15, "adam", [(32, True)] * 14 + [(32, False)]),
        (0.2, 800, 6, "adam", [(32, True)] * 5 + [(32, False)]),
        # The line search: rounds of one gradient and 5 points per start, the last round
        # with the steps left (15 = 6 + 6 + 3).
        (0.5, 500, 15, "line_search", [(32, True), (160, False)] * 2 + [(32, True), (64, False)]),
        (0.2, 800, 6, "line_search", [(32, True), (160, False)]),
    ],
)
def test_gradient_descent_spends_its_descent_share_on_steps(
    share, random_batch, steps, step_rule, descent_calls
):
    calls = []

    def counted(u):
        calls.append((len(u), torch.is_grad_enabled() and u.requires_grad))
        return quadratic(u)

    budget = Budget(samples=1000, starts=32, descent_share=share, step_rule=step_rule)
    result = optimise("gradient_descent", counted, 4, budget, torch.Generator().manual_seed(0))
    # The 32 starts descend as two groups of DESCENT_GROUP (16), one after the other.
    assert DESCENT_GROUP == 16
    per_group = [(size // 2, gradient) for size, gradient in descent_calls]
    assert calls == [(random_batch, False)] + per_group + per_group
    assert result.evaluated == random_batch + 32 * steps <= budget.samples
    assert len(result.history) == 1 + steps


def _normalised_descent_direction(points: torch.Tensor) -> torch.Tensor:
    """-g / max|g| of :func:`quadratic`'s gradient g = 2 (u - OPTIMUM), per row of (S, D)."""
    gradient = 2 * (points - OPTIMUM)
    return -gradient / gradient.abs().amax(dim=-1, keepdim=True)


def test_line_search_scores_points_along_the_normalised_gradient_then_goes_on_from_the_best():
    starts = torch.rand(8, 4, generator=torch.Generator().manual_seed(4), dtype=torch.float64) * 2 - 1
    descent = line_search_descent(quadratic, starts, 12, 0.05, 60.0, trials=5)  # two rounds of 6
    assert descent.costs.shape == (12, 8) and descent.points.shape == (12, 8, 4)
    for row in range(12):
        assert torch.allclose(descent.costs[row], quadratic(descent.points[row]))
    spacing = torch.full((8, 1), 0.05, dtype=torch.float64)
    base = starts
    for first in (0, 6):  # each round: its base, then 5 points k * spacing along the direction
        assert torch.equal(descent.points[first], base)
        direction = _normalised_descent_direction(base)
        for k in range(1, 6):
            expected = (base + k * spacing * direction).clamp(-1, 1)
            assert torch.allclose(descent.points[first + k], expected, atol=1e-12)
        # The next round: from each start's best point of this round, the spacing doubled
        # where the farthest point was best, cut to a sixth where none beat the base.
        round_costs = descent.costs[first : first + 6]
        best = round_costs.argmin(dim=0)
        base = descent.points[first : first + 6][best, torch.arange(8)]
        factor = torch.where(best == 5, 2.0, torch.where(best == 0, 1 / 6, 1.0)).to(torch.float64)
        spacing = spacing * factor[:, None]


def test_line_search_does_not_move_a_start_whose_gradient_is_zero():
    at_optimum = OPTIMUM[None].clone()
    descent = line_search_descent(quadratic, at_optimum, 6, 0.05, 60.0)
    assert torch.equal(descent.points, at_optimum.expand(6, 1, 4))
    assert float(descent.costs.abs().max()) == 0.0


def test_line_search_moves_nothing_along_a_gradient_component_that_is_not_finite():
    def kinked(u):  # a finite cost whose gradient along u[0] is 0 x inf = NaN where u[0] == 0
        return quadratic(u) + 0.0 * u[:, 0].abs().sqrt()

    starts = torch.tensor([[0.0, 0.2, 0.2, 0.2], [0.9, 0.2, 0.2, 0.2]], dtype=torch.float64)
    descent = line_search_descent(kinked, starts, 6, 0.05, 60.0)
    assert torch.isfinite(descent.points).all() and torch.isfinite(descent.costs).all()
    assert float(descent.points[:, 0, 0].abs().max()) == 0.0  # not along the NaN component
    assert float(descent.costs[1:, 0].min()) < float(descent.costs[0, 0])  # downhill along the rest


def test_adam_descent_scores_the_same_points_as_a_full_adam_loop():
    starts = torch.rand(8, 4, generator=torch.Generator().manual_seed(3), dtype=torch.float64) * 2 - 1
    descent = adam_descent(quadratic, starts, 5, 0.05, 60.0)
    variables = starts.clone().requires_grad_(True)
    adam = torch.optim.Adam([variables], lr=0.05)
    for step in range(5):
        costs = quadratic(variables)
        assert torch.equal(descent.points[step], variables.detach())
        assert torch.equal(descent.costs[step], costs.detach())
        adam.zero_grad()
        costs.sum().backward()
        adam.step()
        with torch.no_grad():
            variables.clamp_(-1, 1)


@pytest.mark.parametrize("samples", [100, 150, 300])
def test_a_small_budget_is_not_overrun_by_a_step_of_every_start(samples):
    budget = Budget(samples=samples, starts=32, descent_share=0.2)  # 20-60 descent samples
    result = optimise("gradient_descent", quadratic, 4, budget, torch.Generator().manual_seed(0))
    assert result.evaluated <= samples


@pytest.mark.parametrize("share", [0.0, 1.0, -0.1])
def test_a_descent_share_outside_0_1_is_refused(share):
    with pytest.raises(ValueError, match=f"descent_share must lie in \\(0, 1\\), got {share}"):
        Budget(descent_share=share)


def test_an_unknown_step_rule_or_no_line_search_trials_is_refused():
    with pytest.raises(
        ValueError, match="unknown step_rule 'newton' \\(expected one of line_search, adam\\)"
    ):
        Budget(step_rule="newton")
    with pytest.raises(ValueError, match="line_search_trials must be at least 1, got 0"):
        Budget(line_search_trials=0)


def test_results_stay_in_the_box():
    def edge(u):  # optimum outside the box: the best is on its boundary
        return ((u - 3.0) ** 2).sum(-1)

    for name in OPTIMISERS:
        result = optimise(name, edge, 2, Budget(samples=300, iterations=3), torch.Generator().manual_seed(0))
        assert float(result.parameters.abs().max()) <= 1.0


def test_unknown_optimiser_is_refused():
    with pytest.raises(ValueError, match="unknown optimiser 'annealing'"):
        optimise("annealing", quadratic, 4, Budget(), torch.Generator())


NARROW = torch.tensor([0.62, -0.41, 0.05, 0.83], dtype=torch.float64)


def narrow_well(u: torch.Tensor) -> torch.Tensor:
    """Flat (cost 1, gradient exactly 0) except within 0.15 of NARROW, where it falls to 0: a
    needle that uniform sampling misses. (The gradient of a Gaussian well never vanishes,
    and the line search, which follows its direction at any magnitude, found one from the
    plateau.)"""
    distance2 = ((u - NARROW) ** 2).sum(-1)
    return 1.0 - torch.relu(1.0 - distance2 / 0.15**2) ** 2


@pytest.mark.parametrize("name", OPTIMISERS)
def test_a_prior_near_a_narrow_optimum_finds_it_where_uniform_samples_do_not(name):
    budget = Budget(samples=400, iterations=4, starts=8)
    uniform = optimise(name, narrow_well, 4, budget, torch.Generator().manual_seed(2))
    prior = Prior(centre=NARROW + torch.tensor([0.05, -0.05, 0.05, -0.03], dtype=torch.float64), spread=0.05)
    informed = optimise(name, narrow_well, 4, budget, torch.Generator().manual_seed(2), prior)
    assert uniform.cost > 0.9  # the well is ~1e-4 of the box: uniform samples stay on the plateau
    assert informed.cost < 0.5
    assert informed.evaluated <= budget.samples


def test_the_prior_centre_is_evaluated_first_and_samples_stay_in_the_box():
    centre = torch.tensor([0.99, -0.99, 0.0], dtype=torch.float64)
    samples = random_candidates(200, 3, torch.Generator().manual_seed(0), Prior(centre, 0.5, 0.3), first=True)
    assert torch.equal(samples[0], centre)
    assert float(samples.abs().max()) <= 1.0
    near = samples[1:100]  # the prior's share; the rest are uniform
    assert float((near - centre).abs().mean()) < float((samples[100:] - centre).abs().mean())


def test_without_a_prior_the_draws_are_the_uniform_ones():
    a = random_candidates(50, 3, torch.Generator().manual_seed(4), None, first=True)
    b = torch.rand(50, 3, generator=torch.Generator().manual_seed(4), dtype=torch.float64) * 2 - 1
    assert torch.equal(a, b)


@pytest.mark.parametrize(
    "prior", [None, Prior(centre=torch.zeros(4, dtype=torch.float64), fraction=0.5, spread=0.2)]
)
def test_random_shooting_scores_several_batches_per_call_with_the_same_result(prior):
    calls = []

    def counted(u):
        calls.append(len(u))
        return quadratic(u)

    budget = Budget(samples=550, iterations=1)
    one = optimise("random_shooting", counted, 4, budget, torch.Generator().manual_seed(3), prior)
    assert calls == [100] * 5 + [50]
    calls.clear()
    grouped = optimise(
        "random_shooting", counted, 4, budget, torch.Generator().manual_seed(3), prior, batches_per_call=2
    )
    assert calls == [200, 200, 150]
    assert torch.equal(grouped.parameters, one.parameters)
    assert grouped.history == one.history and grouped.evaluated == one.evaluated == 550
