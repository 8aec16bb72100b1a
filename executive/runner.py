"""Running a cell: build it, run its skill sequence, check success, report.

Until the skills exist (the skills issue), a run builds the cell, settles the scene and
reports it unchanged with every step ``not_run``; the success check is applied for real, so
it reports the failure it sees (the item still lies on the table).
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


def run_trials(
    cell: LoadedCell,
    seeds: list[int],
    *,
    on_report: Callable[[dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """Runs ``cell`` once per seed in one simulator (pose-only resets where possible).

    Args:
        cell: A validated, supported cell.
        seeds: Scene seeds, in order.
        on_report: Called with each run's report as soon as it exists.

    Returns:
        One run report per seed.
    """
    from executive.backends.sim.cell import SimCell  # robosuite import is slow: only when running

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
            scene = sim.state()
            verdict = check_success(
                scene,
                max_tilt_deg=config.success.max_tilt_deg,
                in_shelf_margin_m=config.success.in_shelf_margin_m,
            )
            specs = {placed.spec.name: placed.spec for placed in sim.scene_sample.objects}
            notes = ["skills are not implemented yet: the settled start scene is reported"]
            if not sim.last_reset.settled:
                notes.append(f"objects still moved after {sim.last_reset.settle_steps} settle steps")
            report = build_report(
                config=config,
                seed=seed,
                duration_s=time.perf_counter() - started,
                verdict=verdict,
                kinds={name: spec.kind for name, spec in specs.items()},
                roles={name: spec.role for name, spec in specs.items()},
                steps=[not_run_step(step.skill) for step in config.skills],
                notes=notes,
            )
            reports.append(report)
            if on_report is not None:
                on_report(report)
    finally:
        if sim is not None:
            sim.close()
    return reports
