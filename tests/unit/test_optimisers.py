"""Each optimiser finds the known optimum of a synthetic cost within its budget."""

import pytest
import torch

from models.optimisers import OPTIMISERS, Budget, optimise

OPTIMUM = torch.tensor([0.3, -0.5, 0.7, 0.1], dtype=torch.float64)


def quadratic(u: torch.Tensor) -> torch.Tensor:
    return ((u - OPTIMUM) ** 2).sum(-1)


@pytest.mark.parametrize(
    ("name", "tolerance"), [("random_shooting", 0.35), ("cem", 0.05), ("gradient_descent", 0.02)]
)
def test_optimiser_finds_the_optimum(name, tolerance):
    budget = Budget(samples=2000, iterations=8, starts=8, learning_rate=0.05)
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


def test_results_stay_in_the_box():
    def edge(u):  # optimum outside the box: the best is on its boundary
        return ((u - 3.0) ** 2).sum(-1)

    for name in OPTIMISERS:
        result = optimise(name, edge, 2, Budget(samples=300, iterations=3), torch.Generator().manual_seed(0))
        assert float(result.parameters.abs().max()) <= 1.0


def test_unknown_optimiser_is_refused():
    with pytest.raises(ValueError, match="unknown optimiser 'annealing'"):
        optimise("annealing", quadratic, 4, Budget(), torch.Generator())
