"""Running one order: the cell with the order's objects, through the behavior tree.

:class:`CellOrderRunner` is the service's real skill chain: per order it makes the cell
with the order's item (and bin contents) (:func:`executive.wms.validation.cell_for_order`),
runs it once through :func:`executive.cell.run.run_tree_trials` (the simulator spawns exactly
those objects; on a zenoh cell the executive's reset hands them to the simulated driver,
which spawns them too) and turns the run report into an :class:`RunOutcome`. A stop request (``stop``: a cancel, the service stopping) halts
the tree between ticks as ``executive run`` does on Ctrl-C: the running leaf is preempted,
the robot stopped and holding, the report marked ``interrupted``.

Anything else that runs orders (a test's fast fake chain) implements :class:`OrderRunner`.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

from executive.config.loading import LoadedCell
from executive.wms.messages import ErrorEntry, Order
from executive.wms.validation import cell_for_order

log = logging.getLogger(__name__)

ROBOT_LOSSES = ("(robot_offline)", "(robot_stalled)")  # how a run report names a lost driver


@dataclass(frozen=True)
class RunOutcome:
    """How one order's run ended.

    Attributes:
        status: FINISHED (the success check passed) or FAILED; an interrupted run is FAILED
            with ``interrupted`` set (the service decides: CANCELED, or shut down).
        report: The run report (``executive run``'s contract), where the tree ran.
        errors: Why it failed.
        interrupted: A stop request halted it.
    """

    status: str
    report: dict[str, Any] | None = None
    errors: list[ErrorEntry] = field(default_factory=list)
    interrupted: bool = False


class OrderRunner(Protocol):
    """Runs orders one at a time (the service's worker thread calls it)."""

    def run(self, order: Order, stop: threading.Event, on_step: Callable[[str], None]) -> RunOutcome:
        """Runs ``order`` to its end; returns within a tick or two once ``stop`` is set.

        ``on_step`` is called with each new step (e.g. ``planning sweep``, ``executing sweep``).
        Must not raise for a failed run: a failure is an outcome.
        """
        ...

    def close(self) -> None:
        """Frees what the runner holds (a rollout pool)."""
        ...


class StepReporting:
    """The tree's services, reporting each skill step as the leaves reach it (the rest is
    delegated unchanged)."""

    def __init__(self, services, on_step: Callable[[str], None]):
        self._services = services
        self._on_step = on_step

    def __getattr__(self, name: str):
        return getattr(self._services, name)

    def heuristic(self, request, scene):
        self._on_step(f"choosing {request.skill} (heuristic)")
        return self._services.heuristic(request, scene)

    def plan(self, request, scene, seed):
        self._on_step(f"planning {request.skill}")
        return self._services.plan(request, scene, seed)

    def execution(self, request, parameters):
        self._on_step(f"executing {request.skill}")
        return self._services.execution(request, parameters)


def outcome_of_report(report: dict[str, Any]) -> RunOutcome:
    """The outcome of a finished or interrupted run's report."""
    if report["interrupted"] is not None:
        return RunOutcome("FAILED", report, interrupted=True)
    if report["success"]:
        return RunOutcome("FINISHED", report)
    request = report.get("operator_request") or ""
    if any(loss in request for loss in ROBOT_LOSSES):
        return RunOutcome(
            "FAILED", report, [ErrorEntry(error_type="robot_offline", description=request[:300])]
        )
    failed = [step["skill"] for step in report["steps"] if step["status"] == "failed"]
    reason = request or (
        "the success check failed" + (f" after {', '.join(failed)} failed" if failed else "")
    )
    return RunOutcome("FAILED", report, [ErrorEntry(error_type="stow_failed", description=reason[:300])])


class CellOrderRunner:
    """The real skill chain (see the module docstring).

    Args:
        cell: The served cell.
        heuristic: Heuristic parameters instead of the planner (``executive serve --heuristic``).
        seed: The scene seed of every order's run (the objects' poses are drawn from it).
    """

    def __init__(self, cell: LoadedCell, *, heuristic: bool, seed: int):
        self.cell = cell
        self.heuristic = heuristic
        self.seed = seed
        self._pool = None
        self._pool_started = False

    def run(self, order: Order, stop: threading.Event, on_step: Callable[[str], None]) -> RunOutcome:
        from executive.backends.session import SceneError, SimulationError, UnsupportedCellError
        from executive.cell.run import RunOptions, run_tree_trials
        from executive.tree.skill_leaves import wait_for_abandoned_plans

        on_step("opening the cell")
        order_cell = cell_for_order(order, self.cell)
        options = RunOptions(
            heuristic=self.heuristic,
            stop_event=stop,
            pool=self._rollout_pool(),
            wrap_services=lambda services: StepReporting(services, on_step),
        )
        try:
            reports = run_tree_trials(order_cell, [self.seed], options)
        except (SceneError, SimulationError) as error:
            return RunOutcome("FAILED", errors=[ErrorEntry(error_type="scene_error", description=str(error))])
        except UnsupportedCellError as error:  # a zenoh cell whose driver does not answer
            return RunOutcome(
                "FAILED", errors=[ErrorEntry(error_type="robot_offline", description=str(error))]
            )
        finally:
            wait_for_abandoned_plans()
        if not reports:  # stopped before the run started
            return RunOutcome("FAILED", interrupted=True)
        return outcome_of_report(reports[0])

    def _rollout_pool(self):
        if self.heuristic or self._pool_started:
            return self._pool
        from executive.cell.planning import start_pool

        self._pool = start_pool(self.cell)
        self._pool_started = True
        return self._pool

    def close(self) -> None:
        if self._pool is not None:
            self._pool.close()
            self._pool = None
