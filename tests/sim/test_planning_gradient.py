"""Gradient-descent planning differentiates with respect to the candidates, not the weights.

A planning model's weights do not require a gradient (``load_planning_model``); the
candidates' gradient through the real rollout must be the same, bit for bit, as with
weights that do, and not zero. A planning model pads its edge rows while a gradient is taken
(:meth:`models.dynamics.message_passing.MessagePassingNetwork.propagate`); the gradient must be the
unpadded one, bit for bit.
"""

from __future__ import annotations

import torch

from executive.backends.sim.cell import SimCell
from executive.backends.sim.robot import SimRobot
from executive.cell.control_benchmark import demonstration_for
from executive.cell.planning import SkillPlanner, default_checkpoint
from executive.cell.skills import CellSkills
from executive.config.loading import load_cell
from models.dynamics.training import load_planning_model
from models.planning.costs import candidate_costs


def _push_problem(model):
    cell = load_cell("cell_configs/shelf_035.yaml")
    with SimCell(cell, 0) as sim:
        skills = CellSkills(cell, SimRobot(sim), sim.state)
        planner = SkillPlanner(cell, skills, demonstration_for(("push", "transport")), {"push": model})
        return planner.problem("push", sim.state()).problem


def test_padding_the_edges_under_a_gradient_changes_neither_costs_nor_gradient():
    model = load_planning_model(default_checkpoint("push", "ours"))
    problem = _push_problem(model)
    generator = torch.Generator().manual_seed(1)
    start = torch.rand(5, len(problem.space.names), generator=generator, dtype=torch.float64) * 1.6 - 0.8
    results = []
    for training in (False, True):  # eval: padded (planning); train mode: never padded
        model.train(training)
        candidates = start.clone().requires_grad_(True)
        costs = candidate_costs(model, problem, candidates)
        costs.sum().backward()
        results.append((costs.detach(), candidates.grad))
    model.eval()
    assert torch.equal(results[0][0], results[1][0]) and torch.equal(results[0][1], results[1][1])
    assert results[0][1].abs().sum() > 0


def test_the_candidates_gradient_does_not_need_the_weights_gradient():
    cell = load_cell("cell_configs/shelf_035.yaml")
    frozen = load_planning_model(default_checkpoint("push", "ours"))
    assert not any(parameter.requires_grad for parameter in frozen.parameters())
    trainable = load_planning_model(default_checkpoint("push", "ours")).requires_grad_(True)
    with SimCell(cell, 0) as sim:
        skills = CellSkills(cell, SimRobot(sim), sim.state)
        planner = SkillPlanner(cell, skills, demonstration_for(("push", "transport")), {"push": frozen})
        problem = planner.problem("push", sim.state()).problem
    generator = torch.Generator().manual_seed(0)
    start = torch.rand(3, len(problem.space.names), generator=generator, dtype=torch.float64) * 1.6 - 0.8
    gradients = []
    for model in (frozen, trainable):
        candidates = start.clone().requires_grad_(True)
        candidate_costs(model, problem, candidates).sum().backward()
        gradients.append(candidates.grad)
    assert torch.equal(gradients[0], gradients[1])
    assert gradients[0].abs().sum() > 0
    assert all(parameter.grad is None for parameter in frozen.parameters())
