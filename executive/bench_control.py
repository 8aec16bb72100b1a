"""``executive bench control``: the paper's Tables 2 and 3 in simulation.

For every cell, method and seed the skill chain (the cell's skills, or ``--skills``) runs in
the simulated cell from that seed's scene; the final scene is compared with the
demonstration's final goal mapped onto the *start* scene (the same goal for every method:
:func:`skills.goals.goals_for` of the last skill), by MSE (mm^2), EMD and Chamfer distance
(mm) over the particles of the objects that have a goal pose; success is the cell's success
check; ``item_stowed`` is the item's part of it (the only part the 2-skill set can pass,
since it leaves the shelf objects leaning).

Methods: ``ours`` and ``robocraft`` plan each skill with that model's shipped checkpoints;
``object`` likewise with the object-level model; ``heuristic`` uses the hand-written rules;
``oracle`` (evaluation only) plans with ``ours``, then executes the GNN's best
``ORACLE_CANDIDATES`` candidates in the simulator from the same physics state and keeps the
one whose *real* outcome costs least (an upper bound on what better prediction could buy).
A chain stops at the first skill whose execution fails; its later skills count as not run.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from executive.config.loading import LoadedCell
from executive.demonstrations import DEMOS_DIR, load_demonstration
from executive.success_check import check_success

METHODS = ("ours", "robocraft", "object", "heuristic", "oracle")
ORACLE_CANDIDATES = 32


@dataclass
class TrialResult:
    """One chain run."""

    cell: str
    method: str
    seed: int
    success: bool
    item_stowed: bool
    mse_mm2: float
    emd_mm: float
    cd_mm: float
    plan_time_s: dict[str, float] = field(default_factory=dict)
    statuses: dict[str, str] = field(default_factory=dict)
    decisions: dict[str, str] = field(default_factory=dict)  # per skill: a Plan.decision, or the method


# A plan's decision (models.planning.planner.Plan.decision), or the method that chose without planning.
DECISIONS = ("planned", "kept", "vetoed", "heuristic", "oracle")


def demonstration_for(skills: tuple[str, ...]):
    """The shipped shelf_035 demonstration of this skill set."""
    return load_demonstration(DEMOS_DIR / f"shelf_035_{'_'.join(skills)}.yaml")


def _final_metrics(planner_parts, scene) -> tuple[float, float, float]:
    from executive.skill_planning import SkillPlanner
    from models.dynamics.metrics import chamfer_mm, emd_mm, mse_mm2

    goal = planner_parts.particles_goal
    particles = SkillPlanner.particles_of(scene, planner_parts)
    predicted = particles[goal.has_pose].reshape(-1, 3).numpy()
    target = goal.particles[goal.has_pose].reshape(-1, 3).numpy()
    return mse_mm2(predicted, target), emd_mm(predicted, target), chamfer_mm(predicted, target)


def _oracle_parameters(
    sim,
    robot_factory,
    cell_skills,
    planner,
    skill: str,
    scene,
    *,
    seed: int,
    candidates_kept: int = ORACLE_CANDIDATES,
    prior: str | None = None,
):
    """The GNN's best candidates (drawn as the planner draws them) re-scored in the simulator."""
    from models.planning.costs import candidate_costs, outcome_costs
    from models.planning.optimisers import random_candidates

    parts = planner.problem(skill, scene)
    problem = parts.problem
    _, budget = planner.budget(skill)
    generator = torch.Generator().manual_seed(seed)
    candidates = random_candidates(
        budget.samples, len(problem.space.names), generator, planner.prior(parts, prior), first=True
    )
    with torch.no_grad():
        costs = torch.cat(
            [candidate_costs(planner.models[skill], problem, chunk) for chunk in candidates.split(250)]
        )
    best = candidates[torch.argsort(costs)[:candidates_kept]]
    start = sim.snapshot()
    real_costs = []
    for candidate in best:
        sim.restore(start)
        skills = cell_skills(robot_factory())
        physical = problem.space.to_physical(candidate)
        parameters = {name: float(v) for name, v in zip(problem.space.names, physical)}
        outcome = skills.execute(skill, parameters)
        particles = planner.particles_of(sim.state(), parts)
        cost = float(outcome_costs(particles[None], problem)[0])
        real_costs.append(cost if outcome.state.value == "succeeded" else cost + 1.0)
    sim.restore(start)
    chosen = best[int(np.argmin(real_costs))]
    physical = problem.space.to_physical(chosen)
    return {name: float(v) for name, v in zip(problem.space.names, physical)}


def run_control(
    cells: list[LoadedCell],
    methods: list[str],
    seeds_per_cell: dict[str, list[int]],
    *,
    skills_override: tuple[str, ...] | None = None,
    budget_scale: float = 1.0,
    oracle_candidates: int = ORACLE_CANDIDATES,
    prior: str | None = None,
    pool=None,
    progress=print,
) -> list[TrialResult]:
    """Runs every (cell, method, seed) chain; see the module docstring.

    ``prior`` (``heuristic`` or ``none``) overrides each cell's planner prior. ``pool``: a
    :class:`models.planning.rollout_pool.RolloutPool` that scores the planned methods' candidates
    (the caller owns it; the same plans, faster).
    """
    from executive.backends.sim.cell import SimCell
    from executive.backends.sim.robot import SimRobot
    from executive.run_setup import load_planner_parts
    from executive.skill_planning import SkillPlanner
    from executive.skill_runner import CellSkills

    results = []
    for cell in cells:
        chain = skills_override or tuple(step.skill for step in cell.config.skills)
        demonstration = demonstration_for(chain)
        # The goal particles need a model's particle count: the ours models serve every method.
        # (models, second opinions) by kind; a cell's model.second_opinion serves its own kind.
        models_by_kind: dict[str, tuple[dict, dict]] = {"ours": load_planner_parts(cell, kind="ours")[1:]}
        sim = SimCell(cell, seeds_per_cell[cell.config.cell_id][0])
        try:
            for method in methods:
                kind = "ours" if method == "oracle" else method
                if method != "heuristic" and kind not in models_by_kind:
                    models_by_kind[kind] = load_planner_parts(cell, kind=kind)[1:]
                for seed in seeds_per_cell[cell.config.cell_id]:
                    sim.reset(seed)

                    def cell_skills(robot, cell=cell, sim=sim):
                        return CellSkills(cell, robot, sim.state)

                    skills = cell_skills(SimRobot(sim))
                    start = sim.state()
                    planner = SkillPlanner(
                        cell,
                        skills,
                        demonstration,
                        *models_by_kind.get(kind, models_by_kind["ours"]),
                        pool=pool,
                    )
                    final_goal = planner.problem(chain[-1], start)
                    trial = TrialResult(cell.config.cell_id, method, seed, False, False, 0.0, 0.0, 0.0)
                    failed = False
                    for skill in chain:
                        if failed:
                            trial.statuses[skill] = "not_run"
                            continue
                        scene = sim.state()
                        started = time.perf_counter()
                        if method == "heuristic":
                            parameters = skills.heuristic(skill)
                            trial.decisions[skill] = "heuristic"
                        elif method == "oracle":
                            parameters = _oracle_parameters(
                                sim,
                                lambda sim=sim: SimRobot(sim),
                                cell_skills,
                                planner,
                                skill,
                                scene,
                                seed=seed,
                                candidates_kept=oracle_candidates,
                                prior=prior,
                            )
                            skills = cell_skills(SimRobot(sim))
                            trial.decisions[skill] = "oracle"
                        else:
                            plan, _ = planner.plan(skill, scene, scale=budget_scale, seed=seed, prior=prior)
                            parameters = plan.parameters
                            trial.decisions[skill] = plan.decision
                        trial.plan_time_s[skill] = round(time.perf_counter() - started, 3)
                        outcome = skills.execute(skill, parameters)
                        trial.statuses[skill] = outcome.state.value
                        failed = outcome.state.value != "succeeded"
                    final = sim.state()
                    verdict = check_success(
                        final,
                        max_tilt_deg=cell.config.success.max_tilt_deg,
                        in_shelf_margin_m=cell.config.success.in_shelf_margin_m,
                    )
                    item = next(o for o in final.objects if o.role == "item")
                    trial.success = verdict.success
                    trial.item_stowed = next(v for v in verdict.objects if v.name == item.name).success
                    trial.mse_mm2, trial.emd_mm, trial.cd_mm = _final_metrics(final_goal, final)
                    results.append(trial)
                    progress(
                        f"{cell.config.cell_id} {method} seed {seed}: "
                        f"{'SUCCESS' if trial.success else ('item stowed' if trial.item_stowed else 'failed')} "
                        f"MSE {trial.mse_mm2:.0f} mm^2, plan {sum(trial.plan_time_s.values()):.1f} s "
                        f"{trial.statuses} {trial.decisions}"
                    )
        finally:
            sim.close()
    return results


def summarise(results: list[TrialResult]) -> dict[str, dict[str, Any]]:
    """Per ``cell/method``: success rate, item-stowed rate, metric mean and std, plan time per
    skill, and per skill how many plans ended in each decision (:data:`DECISIONS`)."""
    table: dict[str, dict[str, Any]] = {}
    for key in dict.fromkeys((r.cell, r.method) for r in results):
        rows = [r for r in results if (r.cell, r.method) == key]
        skills = dict.fromkeys(s for r in rows for s in r.plan_time_s)
        table[f"{key[0]}/{key[1]}"] = {
            "cell": key[0],
            "method": key[1],
            "trials": len(rows),
            "success_rate": float(np.mean([r.success for r in rows])),
            "item_stowed_rate": float(np.mean([r.item_stowed for r in rows])),
            **{
                metric: {"mean": float(np.mean(values)), "std": float(np.std(values))}
                for metric, values in (
                    ("mse_mm2", [r.mse_mm2 for r in rows]),
                    ("emd_mm", [r.emd_mm for r in rows]),
                    ("cd_mm", [r.cd_mm for r in rows]),
                )
            },
            "plan_time_s": {
                skill: float(np.mean([r.plan_time_s[skill] for r in rows if skill in r.plan_time_s]))
                for skill in skills
            },
            "decisions": {
                skill: {
                    decision: sum(r.decisions.get(skill) == decision for r in rows)
                    for decision in DECISIONS
                    if any(r.decisions.get(skill) == decision for r in rows)
                }
                for skill in skills
            },
            "seeds": [r.seed for r in rows],
        }
    return table


def decisions_text(decisions: dict[str, dict[str, int]]) -> str:
    """``sweep 3 planned / 16 kept / 1 vetoed, push ...`` (only the decisions that occurred)."""
    return ", ".join(
        f"{skill} " + " / ".join(f"{count} {decision}" for decision, count in counts.items())
        for skill, counts in decisions.items()
    )


def markdown(table: dict[str, dict[str, Any]]) -> str:
    """The summary as a markdown table (the paper's Table 3 layout)."""
    lines = [
        "| cell | method | trials | success | item stowed | MSE mm^2 | EMD mm | CD mm | plan s per skill "
        "| plans: what became of the heuristic |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in table.values():
        plan = ", ".join(f"{skill} {seconds:.1f}" for skill, seconds in row["plan_time_s"].items())
        lines.append(
            f"| {row['cell']} | {row['method']} | {row['trials']} | {row['success_rate']:.2f} | "
            f"{row['item_stowed_rate']:.2f} | {row['mse_mm2']['mean']:.0f} ± {row['mse_mm2']['std']:.0f} | "
            f"{row['emd_mm']['mean']:.1f} | {row['cd_mm']['mean']:.1f} | {plan} | "
            f"{decisions_text(row.get('decisions', {}))} |"
        )
    return "\n".join(lines)
