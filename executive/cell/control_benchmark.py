"""``executive bench control``: the paper's Tables 2 and 3 in simulation, on the cell's own tree.

For every cell, method and seed the skill chain (the cell's skills, or ``--skills``) runs as
the cell's compiled behavior tree (:func:`executive.cell.run.run_tree_trials`, the same
runner as ``executive run``) with the paper's protocol: no retries and no fallbacks, one
attempt per skill, each step's verification recorded but not gating, so a chain stops only
at the first skill whose execution fails (its later skills count as not run). The final
scene is compared with the demonstration's final goal mapped onto the *start* scene (the
same goal for every method: :func:`skills.goals.goals_for` of the last skill), by MSE
(mm^2), EMD and Chamfer distance (mm) over the particles of the objects that have a goal
pose; success is the cell's success check; ``item_stowed`` is the item's part of it (the
only part the 2-skill set can pass, since it leaves the shelf objects leaning).

Methods: ``ours`` and ``robocraft`` plan each skill with that model's shipped checkpoints;
``object`` likewise with the object-level model; ``ours_rs`` is the paper's planner, uniform
random shooting on ``ours`` with none of the cell's safeguards (no heuristic prior, no trust
margin, no second opinion, no ensemble); ``heuristic`` uses the hand-written rules;
``oracle`` (evaluation only) plans with ``ours``, then executes the GNN's best
``ORACLE_CANDIDATES`` candidates in the simulator from the same physics state and keeps the
one whose *real* outcome costs least (an upper bound on what better prediction could buy).
The model-free baselines of Table 2 (``sac``, ``ppo``, ``param_ppo``, :data:`RL_METHODS`)
are trained policies (``executive rl train``, one per cell) evaluated with their
deterministic action on the same seeds by :mod:`executive.rl.table2` into this module's
:class:`TrialResult` rows, against the same final goal (:mod:`executive.rl.final_goal`).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from executive.config.demonstrations import DEMOS_DIR, load_demonstration
from executive.config.loading import LoadedCell
from executive.success_check import check_success

RL_METHODS = ("sac", "ppo", "param_ppo")  # executive.rl.methods.METHOD_NAMES
METHODS = ("ours", "ours_rs", "robocraft", "object", "heuristic", "oracle", *RL_METHODS)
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
    from executive.cell.planning import SkillPlanner
    from models.dynamics.metrics import chamfer_mm, emd_mm, mse_mm2

    goal = planner_parts.particles_goal
    particles = SkillPlanner.particles_of(scene, planner_parts)
    predicted = particles[goal.has_pose].reshape(-1, 3).numpy()
    target = goal.particles[goal.has_pose].reshape(-1, 3).numpy()
    return mse_mm2(predicted, target), emd_mm(predicted, target), chamfer_mm(predicted, target)


def _oracle_parameters(
    session, cell, planner, skill: str, scene, *, seed: int, candidates_kept: int, settings
):
    """The GNN's best candidates (drawn as the planner draws them) re-scored in the simulator.

    Returns:
        (physical parameters, problem parts, the chosen candidate's real cost (m^2), its real
        RMS distance to the goal (mm)).
    """
    from executive.cell.skills import CellSkills
    from models.planning.costs import candidate_costs, goal_error_mm, outcome_costs
    from models.planning.optimisers import random_candidates

    parts = planner.problem(skill, scene)
    problem = parts.problem
    _, budget = planner.budget(skill, settings=settings)
    generator = torch.Generator().manual_seed(seed)
    candidates = random_candidates(
        budget.samples,
        len(problem.space.names),
        generator,
        planner.prior(parts, settings=settings),
        first=True,
    )
    with torch.no_grad():
        costs = torch.cat(
            [candidate_costs(planner.models[skill], problem, chunk) for chunk in candidates.split(250)]
        )
    best = candidates[torch.argsort(costs)[:candidates_kept]]
    truth = session.ground_truth
    start = session.snapshot()
    real_costs, real_errors_mm = [], []
    for candidate in best:
        session.restore(start)
        skills = CellSkills(cell, session.robot, truth)
        physical = problem.space.to_physical(candidate)
        parameters = {name: float(v) for name, v in zip(problem.space.names, physical)}
        outcome = skills.execute(skill, parameters)
        particles = planner.particles_of(truth(), parts)
        cost = float(outcome_costs(particles[None], problem)[0])
        real_costs.append(cost if outcome.state.value == "succeeded" else cost + 1.0)
        real_errors_mm.append(goal_error_mm(particles, problem.goal))
    session.restore(start)
    index = int(np.argmin(real_costs))
    physical = problem.space.to_physical(best[index])
    parameters = {name: float(v) for name, v in zip(problem.space.names, physical)}
    return parameters, parts, real_costs[index], real_errors_mm[index]


class _OracleServices:
    """The tree's services with the oracle's plan: every other call goes to a
    :class:`~executive.cell.services.CellServices` on the session's current robot (the oracle
    restores the simulator, which gives the session a new robot). While an oracle plan
    executes candidates, the guards see the scene from before it (the candidates' motions
    are not the cell's)."""

    def __init__(self, services, session, cell, candidates_kept: int):
        self._services, self._session, self._cell = services, session, cell
        self._candidates_kept = candidates_kept
        self._frozen_scene = None
        self.seed = services.seed

    def __getattr__(self, name):
        return getattr(self._services, name)

    def monitor_scene(self):
        return self._frozen_scene if self._frozen_scene is not None else self._services.monitor_scene()

    def robot_state(self):
        return self._frozen_robot if self._frozen_scene is not None else self._services.robot_state()

    def plan(self, request, scene, seed):
        from executive.cell.services import CellServices
        from executive.tree.records import PlannedParameters

        inner = self._services
        self._frozen_robot = inner.robot_state()
        self._frozen_scene = inner.monitor_scene()
        started = time.perf_counter()
        try:
            parameters, parts, cost, error_mm = _oracle_parameters(
                self._session,
                self._cell,
                inner.planner,
                request.skill,
                scene,
                seed=seed,
                candidates_kept=self._candidates_kept,
                settings=request.budget,
            )
        finally:
            self._services = CellServices(
                inner.cell,
                self._session.robot,
                self._session.perceive,
                monitor=self._session.monitor_scene,
                planner=inner.planner,
                seed=inner.seed,
                budget_scale=inner.budget_scale,
            )
            self._frozen_scene = None
        # NB: the oracle's "prediction" is the simulator's own outcome of the chosen candidate.
        return PlannedParameters(
            skill=request.skill,
            source="planner",
            parameters=parameters,
            cost=cost,
            predicted_error_mm=error_mm,
            plan_time_s=time.perf_counter() - started,
            evaluated=self._candidates_kept,
            optimizer="oracle",
            problem=parts,
        )


def _method_cell(cell, method: str, chain: tuple[str, ...], prior: str | None):
    """The cell as ``method`` runs it: its model kind, prior and skill chain."""
    config = cell.config
    kind = "ours" if method in ("oracle", "heuristic", "ours_rs") else method
    model = config.model
    if method == "ours_rs":  # the paper's planner: the model alone decides
        model = model.model_copy(
            update={"kind": "ours", "second_opinion": None, "checkpoints": {}, "ensemble": []}
        )
        prior = "none"
        config = config.model_copy(
            update={
                "planner": config.planner.model_copy(
                    update={
                        "optimizer": "random_shooting",
                        "trust_margin": "none",
                        "iterations": 1,
                        "cost": "keyframe",
                    }
                )
            }
        )
    elif kind != model.kind:
        # Another kind's shipped checkpoints; the cell's committee and named checkpoints
        # belong to its own kind.
        model = model.model_copy(
            update={"kind": kind, "second_opinion": None, "checkpoints": {}, "ensemble": []}
        )
    planner = config.planner if prior is None else config.planner.model_copy(update={"prior": prior})
    steps = {step.skill: step for step in config.skills}
    update = {
        "model": model,
        "planner": planner,
        "skills": [steps[skill] for skill in chain],
        "demonstration": str(DEMOS_DIR / f"shelf_035_{'_'.join(chain)}.yaml"),
    }
    return dataclasses.replace(cell, config=config.model_copy(update=update))


_DECISION_OF_SOURCE = {
    "planner": "planned",
    "planner (kept the heuristic prior)": "kept",
    "planner (kept the heuristic prior, vetoed by the second opinion)": "vetoed",
    "heuristic": "heuristic",
}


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
    :class:`models.planning.rollout_pool.RolloutPool` that scores the planned methods'
    candidates (the caller owns it; the same plans, faster). The RL methods are not run here
    (:func:`executive.rl.table2.policy_trials`, a layer above the cell).
    """
    from executive.cell.run import RunOptions, run_tree_trials

    results: list[TrialResult] = []
    for cell in cells:
        chain = skills_override or tuple(step.skill for step in cell.config.skills)
        for method in methods:
            trials = _MethodTrials(
                _method_cell(cell, method, chain, prior), method, oracle_candidates, progress
            )
            options = RunOptions(
                heuristic=method == "heuristic",
                recovery="none",
                pool=pool,
                budget_scale=budget_scale,
                wrap_services=trials.wrap,
                on_start=trials.on_start,
                on_end=trials.on_end,
            )
            run_tree_trials(trials.cell, seeds_per_cell[cell.config.cell_id], options)
            results += trials.results
    return results


class _MethodTrials:
    """One (cell, method)'s trials: the goal on each start scene, the metrics of each end."""

    def __init__(self, cell: LoadedCell, method: str, oracle_candidates: int, progress):
        from executive.cell.planning import load_planner_parts

        self.cell, self.method, self.progress = cell, method, progress
        self.oracle_candidates = oracle_candidates
        # The goal particles need a model's particle count: the method's own models (ours
        # for the heuristic and the oracle).
        self.demonstration, self.goal_models, _ = load_planner_parts(cell)
        self.chain = tuple(step.skill for step in cell.config.skills)
        self.results: list[TrialResult] = []
        self._session = None
        self._goal = None

    def on_start(self, session, seed: int) -> None:
        from executive.cell.planning import SkillPlanner
        from executive.cell.skills import CellSkills

        self._session = session
        truth = session.ground_truth
        planner = SkillPlanner(
            self.cell, CellSkills(self.cell, session.robot, truth), self.demonstration, self.goal_models
        )
        self._goal = planner.problem(self.chain[-1], truth())

    def wrap(self, services):
        if self.method != "oracle":
            return services
        return _OracleServices(services, self._session, self.cell, self.oracle_candidates)

    def on_end(self, session, report: dict[str, Any]) -> None:
        config = self.cell.config
        final = session.ground_truth()
        verdict = check_success(
            final,
            max_tilt_deg=config.success.max_tilt_deg,
            in_shelf_margin_m=config.success.in_shelf_margin_m,
        )
        item = next(o for o in final.objects if o.role == "item")
        trial = TrialResult(
            config.cell_id, self.method, report["seed"], verdict.success, False, 0.0, 0.0, 0.0
        )
        trial.item_stowed = next(v for v in verdict.objects if v.name == item.name).success
        trial.mse_mm2, trial.emd_mm, trial.cd_mm = _final_metrics(self._goal, final)
        for step in report["steps"]:
            trial.statuses[step["skill"]] = step["status"]
            if step["status"] == "not_run":
                continue
            trial.plan_time_s[step["skill"]] = round(step["plan_time_s"] or 0.0, 3)
            source = step["parameter_source"]
            trial.decisions[step["skill"]] = (
                "oracle" if self.method == "oracle" else _DECISION_OF_SOURCE.get(source, str(source))
            )
        self.results.append(trial)
        self.progress(
            f"{trial.cell} {self.method} seed {trial.seed}: "
            f"{'SUCCESS' if trial.success else ('item stowed' if trial.item_stowed else 'failed')} "
            f"MSE {trial.mse_mm2:.0f} mm^2, plan {sum(trial.plan_time_s.values()):.1f} s "
            f"{trial.statuses} {trial.decisions}"
        )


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


def table2_markdown(table: dict[str, dict[str, Any]]) -> str:
    """The summary in the paper's Table 2 layout: final-state MSE in mm^2 and, as the paper
    prints it, in mm^2 / 1000; EMD and CD in mm (mean ± std); success and item-stowed rates."""
    lines = [
        "| cell | method | trials | MSE mm^2 | MSE mm^2/1000 (the paper's column) | EMD mm | CD mm | success | item stowed |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in table.values():
        mse, emd, cd = row["mse_mm2"], row["emd_mm"], row["cd_mm"]
        lines.append(
            f"| {row['cell']} | {row['method']} | {row['trials']} | {mse['mean']:.0f} ± {mse['std']:.0f} | "
            f"{mse['mean'] / 1000:.3f} ± {mse['std'] / 1000:.3f} | {emd['mean']:.1f} ± {emd['std']:.1f} | "
            f"{cd['mean']:.1f} ± {cd['std']:.1f} | {row['success_rate']:.2f} | {row['item_stowed_rate']:.2f} |"
        )
    return "\n".join(lines)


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
