"""Running a cell: build it, run its skill sequence, check success, report.

Without ``heuristic`` each step is planned: the cell's dynamics model (the shipped
checkpoints of ``model.kind``, or ``model.checkpoints``) and optimiser search the skill's
parameters against the demonstration's keyframe for that step (:mod:`executive.skill_planning`),
then the primitive executes them. With ``heuristic=True`` each step runs with heuristic
parameters. A step that fails ends the sequence (retries and fallbacks are the behavior
tree's, a later issue) and the rest are reported ``not_run``. The success check is always
applied for real, so a run never reports a success it did not check.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from executive.config.loading import LoadedCell
from executive.run_report import build_report, not_run_step
from executive.success_check import check_success


class UnsupportedCellError(Exception):
    """The cell is valid but asks for something this build cannot do yet."""


def check_supported(cell: LoadedCell) -> None:
    """Raises :class:`UnsupportedCellError` naming the field this build cannot serve."""
    config = cell.config
    if config.backend.kind != "sim":
        raise UnsupportedCellError(
            "backend.kind: 'zenoh' is valid but the zenoh robot backend is not implemented yet; use 'sim'"
        )


def _executed_step(outcome) -> dict[str, Any]:
    from skills.execution import ExecutionState

    return {
        "skill": outcome.skill,
        "params": {name: round(value, 5) for name, value in outcome.parameters.items()},
        "status": "succeeded" if outcome.state is ExecutionState.SUCCEEDED else "failed",
        "attempts": 1,
        "fallbacks": [],
        "plan_time_s": None,
        "predicted_error_mm": None,
        "achieved_error_mm": None,
        "reason": outcome.reason,
        "checks": outcome.checks,
        "robot_time_s": round(outcome.robot_time_s, 3),
    }


def load_planner_parts(
    cell: LoadedCell, skills_override: tuple[str, ...] | None = None, kind: str | None = None
):
    """The demonstration and the per-skill dynamics models a planned run needs.

    Raises:
        UnsupportedCellError: No demonstration is configured, or a checkpoint is missing.
    """
    from executive.demonstrations import DemonstrationError, load_demonstration
    from executive.skill_planning import default_checkpoint
    from models.training import TrainingError, load_model

    config = cell.config
    if config.demonstration is None:
        raise UnsupportedCellError(
            "demonstration: a planned run needs a demonstration file (or use --heuristic)"
        )
    try:
        demonstration = load_demonstration(cell.resolve(config.demonstration))
    except DemonstrationError as error:
        raise UnsupportedCellError(str(error).splitlines()[0]) from None
    kind = kind or config.model.kind
    models = {}
    for step in config.skills:
        path = (
            cell.resolve(config.model.checkpoints[step.skill])
            if step.skill in config.model.checkpoints and kind == config.model.kind
            else default_checkpoint(step.skill, kind)
        )
        try:
            models[step.skill] = load_model(path)
        except TrainingError as error:
            raise UnsupportedCellError(f"model: {error}") from None
    return demonstration, models


def _planned_step(planner, skills, sim, skill: str, seed: int, on_plan=None) -> tuple[dict[str, Any], Any]:
    scene = sim.state()
    plan, parts = planner.plan(skill, scene, seed=seed)
    if on_plan is not None:
        on_plan(skill, plan)
    outcome = skills.execute(skill, plan.parameters)
    entry = _executed_step(outcome)
    entry["plan_time_s"] = round(plan.plan_time_s, 3)
    entry["predicted_error_mm"] = round(plan.predicted_error_mm, 2)
    entry["achieved_error_mm"] = round(planner.achieved_error_mm(parts, sim.state()), 2)
    entry["plan"] = {"optimizer": plan.optimiser, "candidates": plan.evaluated, "cost": plan.cost}
    return entry, parts


def run_trials(
    cell: LoadedCell,
    seeds: list[int],
    *,
    heuristic: bool = False,
    on_report: Callable[[dict[str, Any]], None] | None = None,
    on_step: Callable[[dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """Runs ``cell`` once per seed in one simulator (pose-only resets where possible).

    Args:
        cell: A validated, supported cell.
        seeds: Scene seeds, in order.
        heuristic: Run the skill sequence with heuristic parameters.
        on_report: Called with each run's report as soon as it exists.
        on_step: Called with each executed step's report entry.

    Returns:
        One run report per seed.
    """
    from executive.backends.sim.cell import SimCell  # robosuite import is slow: only when running
    from executive.backends.sim.robot import SimRobot
    from executive.skill_runner import CellSkills

    check_supported(cell)
    config = cell.config
    planned = None if heuristic else load_planner_parts(cell)
    reports = []
    sim: SimCell | None = None
    try:
        for seed in seeds:
            started = time.perf_counter()
            if sim is None:
                sim = SimCell(cell, seed)
            else:
                sim.reset(seed)
            steps: list[dict[str, Any]] = []
            last_goal = None
            if heuristic:
                skills = CellSkills(cell, SimRobot(sim), sim.state)
                failed = False
                for step in config.skills:
                    if failed:
                        steps.append(not_run_step(step.skill))
                        continue
                    entry = _executed_step(skills.execute(step.skill, skills.heuristic(step.skill)))
                    steps.append(entry)
                    failed = entry["status"] != "succeeded"
                    if on_step is not None:
                        on_step(entry)
            else:
                from executive.skill_planning import SkillPlanner

                skills = CellSkills(cell, SimRobot(sim), sim.state)
                planner = SkillPlanner(cell, skills, *planned)
                failed = False
                for step in config.skills:
                    if failed:
                        steps.append(not_run_step(step.skill))
                        continue
                    entry, last_goal = _planned_step(planner, skills, sim, step.skill, seed)
                    steps.append(entry)
                    failed = entry["status"] != "succeeded"
                    if on_step is not None:
                        on_step(entry)
            scene = sim.state()
            verdict = check_success(
                scene,
                max_tilt_deg=config.success.max_tilt_deg,
                in_shelf_margin_m=config.success.in_shelf_margin_m,
            )
            specs = {placed.spec.name: placed.spec for placed in sim.scene_sample.objects}
            notes = []
            if not sim.last_reset.settled:
                notes.append(f"objects still moved after {sim.last_reset.settle_steps} settle steps")
            report = build_report(
                config=config,
                seed=seed,
                duration_s=time.perf_counter() - started,
                verdict=verdict,
                kinds={name: spec.kind for name, spec in specs.items()},
                roles={name: spec.role for name, spec in specs.items()},
                steps=steps,
                notes=notes,
            )
            if last_goal is not None:
                _fill_goal_errors(report, planner, last_goal, scene)
            reports.append(report)
            if on_report is not None:
                on_report(report)
    finally:
        if sim is not None:
            sim.close()
    return reports


def _fill_goal_errors(report: dict[str, Any], planner, parts, scene) -> None:
    """Per object, the RMS distance (mm) of its particles to the last planned step's goal."""
    from models.planner import goal_error_mm
    from models.planning_scene import GoalParticles

    goal = parts.particles_goal
    particles = planner.particles_of(scene, parts)
    for index, name in enumerate(parts.problem.scene.names):
        if not bool(goal.has_pose[index]):
            continue
        single = GoalParticles(
            goal.particles[index : index + 1],
            goal.has_pose[index : index + 1],
            goal.inside[index : index + 1],
        )
        error = goal_error_mm(particles[index : index + 1], single)
        for entry in report["objects"]:
            if entry["name"] == name:
                entry["goal_error_mm"] = round(error, 2)
