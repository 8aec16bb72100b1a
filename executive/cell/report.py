"""The run report: the JSON contract of ``executive run``; keys are only ever added.

Keys (all always present): ``success`` (bool, from the success check only), ``seed``,
``cell`` (id), ``duration_s``; ``objects``: per object ``name``, ``kind``, ``role``,
``in_shelf``, ``protrusion_m``, ``tilt_deg``, ``position_m`` and ``goal_error_mm`` (null
until goals exist); ``steps``: per skill step ``skill``, ``params``, ``status``,
``attempts``, ``fallbacks`` (what ran), ``plan_time_s``, ``predicted_error_mm``,
``achieved_error_mm`` (null where not applicable), ``parameter_source`` (``planner``,
``planner (kept the heuristic prior)``, ``planner (kept the heuristic prior, vetoed by the second
opinion)``, ``heuristic``; null if not run), ``predicted_worst_tilt_deg`` (the plan's largest
predicted final tilt of the objects that must end inside the shelf), ``predicted_success``
(that prediction passes the success check's tilt and protrusion) and ``ensemble_size``
(models whose costs chose the plan; all three null for heuristic parameters); ``operator_request`` (null, or why the run
stopped for a person); ``interrupted`` (null, or the ``node``, ``step`` and ``tick`` a stop
request preempted); ``error`` (null, or why the run could not start: ``"scene: <message>"``
where the seed's scene could not be built, :func:`scene_failure_report`); ``notes`` (free
text for people, not part of the contract). Reports of a tree that ran also carry
``tree_status`` (the root's final status; null where no tree ran). ``--trials`` wraps reports as ``{"interrupted": ..., "trials": [...],
"success_rate": x, "finished": n}`` (:func:`trials_report`): a trial a stop request
preempted stays in ``trials`` (its own ``interrupted`` says where) but is not counted; a seed
whose scene could not be built is a finished, failed trial (its ``error`` says why, its
steps are ``not_run``, its ``objects`` empty).

Every file is written atomically (a temporary file in the same folder, then ``os.replace``)
with mode 0644 less the umask: :func:`write_json_atomically`, :func:`write_bytes_atomically`
and, for writers that take a path, :func:`atomic_output`.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from executive.config.messages import one_line
from executive.config.schema import CellConfig
from executive.success_check import SuccessReport
from executive.tree.run_log import temporary_beside

REPORT_VERSION = 1
STEP_STATUSES = ("not_run", "succeeded", "failed", "interrupted")


def not_run_step(skill: str) -> dict[str, Any]:
    """The entry of a configured step that did not execute."""
    return {
        "skill": skill,
        "params": None,
        "status": "not_run",
        "attempts": 0,
        "fallbacks": [],
        "plan_time_s": None,
        "predicted_error_mm": None,
        "achieved_error_mm": None,
        "parameter_source": None,
        "predicted_worst_tilt_deg": None,
        "predicted_success": None,
        "ensemble_size": None,
    }


def build_report(
    *,
    config: CellConfig,
    seed: int,
    duration_s: float,
    verdict: SuccessReport,
    kinds: dict[str, str],
    roles: dict[str, str],
    steps: list[dict[str, Any]],
    operator_request: str | None = None,
    notes: list[str] | None = None,
    interrupted: dict[str, Any] | None = None,
    error: str | None = None,
) -> dict[str, Any]:
    """Assembles one run's report.

    Args:
        config: The cell that ran.
        seed: The scene seed.
        duration_s: Wall time of the run.
        verdict: The success check of the final scene.
        kinds: Object name -> catalog key or ``random_box``.
        roles: Object name -> ``shelf`` or ``item``.
        steps: One entry per configured skill step (see :func:`not_run_step`).
        operator_request: Why the run stopped for a person, if it did.
        notes: Free-text remarks for people (not part of the contract).
        interrupted: What a stop request preempted, if one did.
        error: Why the run could not start (``"scene: ..."``); None for a run that started.
    """
    return {
        "report_version": REPORT_VERSION,
        "success": bool(verdict.success),
        "seed": seed,
        "cell": config.cell_id,
        "duration_s": round(duration_s, 4),
        "objects": [
            {
                "name": v.name,
                "kind": kinds[v.name],
                "role": roles[v.name],
                "in_shelf": v.in_shelf,
                "protrusion_m": round(v.protrusion_m, 5),
                "tilt_deg": round(v.tilt_deg, 3),
                "position_m": [round(c, 5) for c in v.position_in_world_m],
                "goal_error_mm": None,
            }
            for v in verdict.objects
        ],
        "steps": steps,
        "operator_request": operator_request,
        "interrupted": interrupted,
        "error": error,
        "notes": notes or [],
    }


def scene_failure_report(config: CellConfig, seed: int, message: str, *, duration_s: float) -> dict[str, Any]:
    """The report of a seed whose scene could not be built: failed, every configured step
    ``not_run``, no objects, ``error`` ``"scene: <message>"`` and ``tree_status`` null.

    Args:
        config: The cell.
        seed: The seed whose scene could not be set up.
        message: Why (the backend's ``SceneError`` or ``SimulationError`` text).
        duration_s: Wall time spent trying.
    """
    report = build_report(
        config=config,
        seed=seed,
        duration_s=duration_s,
        verdict=SuccessReport(success=False, objects=()),
        kinds={},
        roles={},
        steps=[not_run_step(step.skill) for step in config.skills],
        error=f"scene: {one_line(message)}",
    )
    report["tree_status"] = None
    return report


def trials_report(reports: list[dict[str, Any]], seeds: list[int] | None = None) -> dict[str, Any]:
    """Wraps several runs: ``{"interrupted": ..., "trials": [...], "success_rate": x, "finished": n}``.

    ``interrupted`` (first, so a reader sees it at the top): null, or the ``seed``, ``node``,
    ``step`` and ``tick`` of the trial a stop request preempted (``node``, ``step`` and
    ``tick`` null where the stop came between trials: ``seed`` is then the first one that
    did not run; that needs ``seeds``, the seeds asked for). ``success_rate`` is over the
    ``finished`` trials: an interrupted one is neither a success nor a failure.
    """
    finished = [report for report in reports if report.get("interrupted") is None]
    interrupted = None
    stopped = next((report for report in reports if report.get("interrupted") is not None), None)
    if stopped is not None:
        interrupted = {"seed": stopped["seed"], **stopped["interrupted"]}
    elif seeds is not None and len(reports) < len(seeds):
        interrupted = {"seed": seeds[len(reports)], "node": None, "step": None, "tick": None}
    successes = sum(1 for report in finished if report["success"])
    return {
        "interrupted": interrupted,
        "trials": reports,
        "success_rate": successes / len(finished) if finished else 0.0,
        "finished": len(finished),
    }


@contextmanager
def atomic_output(path: str | Path) -> Iterator[Path]:
    """A temporary path to write ``path``'s content to (its extension kept, for writers that
    choose the format by it); renamed to ``path`` when the block ends, removed if it raises.

    The temporary file exists (empty, mode 0644 less the umask) when the block starts.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = temporary_beside(path, suffix=f".tmp{path.suffix}")
    os.close(handle)
    try:
        yield temporary
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


def write_bytes_atomically(path: str | Path, data: bytes) -> None:
    """Writes ``data`` to ``path`` through a temporary file, so a crash never leaves half a file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = temporary_beside(path)
    try:
        with os.fdopen(handle, "wb") as stream:
            stream.write(data)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


def write_json_atomically(path: str | Path, payload: dict[str, Any], *, indent: int = 2) -> None:
    """Writes JSON to ``path`` through a temporary file, so a crash never leaves half a file
    (mode 0644 less the umask)."""
    write_bytes_atomically(path, (json.dumps(payload, indent=indent) + "\n").encode("utf-8"))
