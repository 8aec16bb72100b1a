"""Gradient-descent planning differentiates with respect to the candidates, not the weights.

A planning model's weights do not require a gradient (``load_planning_model``); the
candidates' gradient through the real rollout must be the same, bit for bit, as with
weights that do, and not zero.
"""

from __future__ import annotations

import torch

from executive.backends.sim.cell import SimCell
from executive.backends.sim.robot import SimRobot
from executive.bench_control import demonstration_for
from executive.config.loading import load_cell
from executive.skill_planning import SkillPlanner, default_checkpoint
from executive.skill_runner import CellSkills
from models.planner import candidate_costs
from models.training import load_planning_model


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
