"""The cell YAML's skill section compiled into a py_trees tree: a pure function, no I/O.

The compiled tree (``executive tree CELL.yaml`` prints it)::

    [o] stow <cell>                       reactive sequence: guards re-checked every tick
        guard: robot fault                RobotFaultGuard
        guard: workspace                  WorkspaceGuard
        [-] skills                        sequence with memory
            [?] <skill>                   one selector per step, memory: try in order
                Retry (retry + 1 times)
                    [-] <skill> attempt   BeginAttempt, Perceive, Plan, Execute, Verify
                [-] fallback 1: ...       a skill step (that skill, then this step again),
                                          replan (a larger budget) or heuristic
                operator / abort          StopForOperator / AbortRun (end the list)
                <skill> failed            StepFailed: everything else failed
            verify cell                   VerifyCell

With ``recovery="none"`` (the paper's protocol, ``bench control``) each step is one attempt
(perceive, plan, execute, verify) with no retry and no fallback; its verification is
recorded but does not stop the chain, which ends at the first skill whose execution fails.

Leaves get their services at ``BehaviourTree.setup(services=...)``, never here.
"""

from __future__ import annotations

import dataclasses
from typing import Literal

import py_trees

from executive.config.schema import CellConfig, PlannerBudget, SkillFallback, SkillStep
from executive.tree.cell_leaves import (
    AbortRun,
    BeginAttempt,
    RobotFaultGuard,
    StepFailed,
    StopForOperator,
    VerifyCell,
    WorkspaceGuard,
)
from executive.tree.records import PlanBudget, SkillRequest
from executive.tree.skill_leaves import ExecuteSkill, PerceiveScene, PlanSkill, VerifySkill
from skills.primitive import PrimitiveLimits
from skills.registry import primitive

Mode = Literal["planned", "heuristic"]
Recovery = Literal["cell", "none"]  # the cell file's retries and fallbacks, or none at all
REPLAN_BUDGET_FACTOR = 4  # ``replan``: this many times the samples and the time limit
MAX_PLAN_TIME_LIMIT_S = 600.0  # the schema's cap on a plan's time limit


def _budget(budget: PlannerBudget) -> PlanBudget:
    return PlanBudget(
        budget.optimizer,
        budget.samples,
        budget.iterations,
        budget.time_limit_s,
        budget.prior,
        budget.prior_fraction,
        budget.prior_spread,
        budget.trust_margin,
        budget.cost,
    )


def _request(
    step: SkillStep, source: str, budget: PlanBudget, bounds: dict[str, tuple[float, float]] | None = None
) -> SkillRequest:
    merged = {**step.bounds, **(bounds or {})}
    return SkillRequest(
        skill=step.skill,
        source=source,
        bounds=tuple((name, float(low), float(high)) for name, (low, high) in merged.items()),
        budget=budget,
        max_duration_s=step.max_duration_s,
    )


def _attempt_leaves(
    owner: str, request: SkillRequest, limits: PrimitiveLimits, prefix: str, *, gate: bool = True
) -> list:
    skill = request.skill
    threshold = primitive(skill).verify_label.format(tilt=limits.max_tilt_deg)
    return [
        PerceiveScene(f"{prefix}perceive", owner),
        PlanSkill(f"{prefix}plan {skill} [{request.source}]", owner, request),
        ExecuteSkill(f"{prefix}execute {skill} (<= {request.max_duration_s:g} s)", owner, request),
        VerifySkill(
            f"{prefix}verify {skill} ({threshold}{'' if gate else '; recorded only'})",
            owner,
            skill,
            limits,
            gate=gate,
        ),
    ]


def _fallback(
    config: CellConfig, step: SkillStep, fallback, index: int, mode: Mode, default: SkillRequest
) -> py_trees.behaviour.Behaviour:
    owner = step.skill
    limits = config.primitive_limits()
    base = _budget(config.planner)
    name = f"{owner} fallback {index}"
    if fallback == "operator":
        return StopForOperator(f"{name}: operator", owner)
    if fallback == "abort":
        return AbortRun(f"{name}: abort", owner)
    if fallback in ("heuristic", "replan"):
        if fallback == "heuristic" or mode == "heuristic":
            # NB: a heuristic run has no planner, so its ``replan`` is a fresh heuristic
            # attempt on the re-perceived scene.
            request = _request(step, "heuristic", base)
        else:
            request = _request(
                step,
                "planner",
                dataclasses.replace(
                    base,
                    samples=base.samples * REPLAN_BUDGET_FACTOR,
                    time_limit_s=min(MAX_PLAN_TIME_LIMIT_S, base.time_limit_s * REPLAN_BUDGET_FACTOR),
                ),
            )
        label = fallback if mode == "planned" or fallback == "heuristic" else "replan (heuristic: no planner)"
        return py_trees.composites.Sequence(
            f"{name}: {label}",
            memory=True,
            children=[
                BeginAttempt(f"{name}: begin", owner, fallback),
                *_attempt_leaves(owner, request, limits, f"{owner} fb{index}: "),
            ],
        )
    assert isinstance(fallback, SkillFallback)
    other = next(s for s in config.skills if s.skill == fallback.skill)  # validated: a step of the cell
    overrides = fallback.planner.model_dump(exclude_none=True) if fallback.planner is not None else {}
    budget = PlanBudget(**{**base.__dict__, **overrides})
    source = "heuristic" if mode == "heuristic" else "planner"
    children = [BeginAttempt(f"{name}: begin", owner, fallback.skill)]
    children += _attempt_leaves(
        owner, _request(other, source, budget, fallback.bounds), limits, f"{owner} fb{index}: "
    )
    if fallback.skill != owner:
        # "sweep, then transport again": the other skill, then this step's own attempt.
        children += _attempt_leaves(owner, default, limits, f"{owner} fb{index} again: ")
    label = fallback.skill if fallback.skill == owner else f"{fallback.skill}, then {owner} again"
    return py_trees.composites.Sequence(f"{name}: {label}", memory=True, children=children)


def compile_step(
    config: CellConfig, step: SkillStep, mode: Mode = "planned", recovery: Recovery = "cell"
) -> py_trees.behaviour.Behaviour:
    """The subtree of one skill step: its retried attempt, its fallbacks in order, failure
    (``recovery="none"``: the one attempt alone, its verification recorded only)."""
    owner = step.skill
    source = "heuristic" if mode == "heuristic" else "planner"
    default = _request(step, source, _budget(config.planner))
    attempt = py_trees.composites.Sequence(
        f"{owner} attempt",
        memory=True,
        children=[
            BeginAttempt(f"{owner} begin", owner),
            *_attempt_leaves(
                owner, default, config.primitive_limits(), f"{owner}: ", gate=recovery == "cell"
            ),
        ],
    )
    if recovery == "none":
        return attempt
    first: py_trees.behaviour.Behaviour = attempt
    if step.retry > 0:
        first = py_trees.decorators.Retry(
            f"{owner} retry x{step.retry}", attempt, num_failures=step.retry + 1
        )
    children = [first]
    for index, fallback in enumerate(step.fallbacks, start=1):
        children.append(_fallback(config, step, fallback, index, mode, default))
        if fallback in ("operator", "abort"):
            break  # both end the run: anything listed after them could never run
    children.append(StepFailed(f"{owner} failed", owner))
    return py_trees.composites.Selector(owner, memory=True, children=children)


def compile_tree(
    config: CellConfig, *, mode: Mode = "planned", recovery: Recovery = "cell"
) -> py_trees.behaviour.Behaviour:
    """Compiles a validated cell into the root of its behavior tree (pure: no I/O).

    Args:
        config: The validated cell.
        mode: ``planned`` (the optimiser chooses parameters) or ``heuristic`` (the
            heuristic baseline does, also for ``replan``).
        recovery: ``cell`` (the cell file's retries and fallbacks) or ``none`` (the paper's
            protocol: one attempt per skill, see the module docstring).

    Returns:
        The root; tick it through ``py_trees.trees.BehaviourTree(root)`` after
        ``setup(services=...)``.
    """
    skills = py_trees.composites.Sequence(
        "skills",
        memory=True,
        children=[
            *(compile_step(config, step, mode, recovery) for step in config.skills),
            VerifyCell("verify cell"),
        ],
    )
    return py_trees.composites.Sequence(
        f"stow {config.cell_id}",
        memory=False,
        children=[RobotFaultGuard("guard: robot fault"), WorkspaceGuard("guard: workspace"), skills],
    )
