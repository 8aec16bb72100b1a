"""Running a cell: build it, run its skill sequence, check success, report.

With ``heuristic=True`` each step runs the primitive with heuristic parameters; a step that
fails ends the sequence (retries and fallbacks are the behavior tree's, a later issue) and
the rest are reported ``not_run``. Without it (until the planner lands) a run builds the
cell, settles the scene and reports it unchanged. The success check is always applied for
real, so a run never reports a success it did not check.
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
    if config.perception.source != "ground_truth":
        raise UnsupportedCellError(
            "perception.source: 'vision' is valid but vision perception is not implemented yet; use 'ground_truth'"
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
                steps = [not_run_step(step.skill) for step in config.skills]
            scene = sim.state()
            verdict = check_success(
                scene,
                max_tilt_deg=config.success.max_tilt_deg,
                in_shelf_margin_m=config.success.in_shelf_margin_m,
            )
            specs = {placed.spec.name: placed.spec for placed in sim.scene_sample.objects}
            notes = (
                []
                if heuristic
                else [
                    "no planner yet: the settled start scene is reported (use --heuristic to run the skills)"
                ]
            )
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
            reports.append(report)
            if on_report is not None:
                on_report(report)
    finally:
        if sim is not None:
            sim.close()
    return reports
