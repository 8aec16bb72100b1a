"""The generalisation suite: the tree on cells drawn from a fixed distribution, planned against heuristic.

Each cell of the suite is shelf_035.yaml (its skills, bounds, planner, model, success check,
cameras, fixtures and demonstration) with its scene replaced by a draw of the cell's seed:

- the shelf width uniform in [0.18, 0.35] m;
- 2-4 shelf objects, each a catalog shelf object (uniform over the catalog's rigid ones) or a
  random box with even odds; a random box has the collection cell's shelf-box size range
  and its density range times the cell's density factor, uniform in [1, 2] (one factor per
  cell: heavier cells, every box of it alike; the scene seed draws each box in its range);
- the tilt range [5, 30] deg of every shelf object (the scene seed draws each tilt), leaning
  towards a side drawn per cell (``negative_y`` or ``positive_y`` with even odds);
- the item a flat catalog object (role ``table``, rigid) or a random box with the collection
  cell's item range (density times the same factor), with even odds;
- the masses the planner's models are given off by up to 20 % (``model.mass_error_fraction``
  0.2: each object's mass times a factor uniform in [0.8, 1.2], one per object and seed, as
  a warehouse's records would be; the heuristic does not use masses).

The ranges are those of ``cell_configs/collection.yaml`` (a unit test holds them equal). The
tuning split is seeds 0-199, the test split seeds 1000-1059; tune only on the tuning split.
A draw the cell schema refuses (``executive.config.loading``: mostly the free-slot rule, a
narrow shelf cannot hold four thick objects upright) is drawn again with the next draw
index; the rate of such redraws over the whole split is reported against the suite's bar
of 10 %. A cell whose scene cannot be built for its seed is not drawn again: it is a failed
trial with cause ``scene`` (``executive run --trials`` reports it as a failed trial).

Each cell is written to ``OUT/cells/gen_SEED.yaml`` (the catalog beside it; the shipped
demonstration by its absolute path) and validated with :func:`executive.config.loading.load_cell`,
so ``executive run OUT/cells/gen_1000.yaml`` reruns one trial as the suite ran it. Methods:
``planned`` (the cell as drawn), ``heuristic`` (``--heuristic``) and ``prior_none`` (the cell
with ``planner.prior: none``, pure model-based planning from uniform samples,
``OUT/cells/gen_SEED_prior_none.yaml``). Each (cell, method) is one ``executive run CELL
--trials 1 --report OUT/reports/gen_SEED_METHOD.json`` process with ``OMP_NUM_THREADS=1``
(its output in ``OUT/logs/``), ``--jobs`` at a time; a trial whose report exists (and was
not interrupted) is not run again, so an interrupted suite resumes. Every finished trial is
printed as it comes, with the progress count.

What is counted, all from the run reports: "success" is the report's ``success`` (the cell's
success check); "item stowed" is the transport step's ``checks.stowed`` (or the item's
``in_shelf`` where transport was not verified); the failure cause is ``scene`` (the report's
``error``), ``interrupted``, the first step whose status is not ``succeeded`` with a short
class of its reason (``sweep: failed (verification)``, ``transport: failed (robot fault)``,
:func:`failure_cause`), or ``cell check`` when every step succeeded but the success check
failed. Planned vs heuristic and prior_none vs heuristic are compared on the same cells: the
paired difference in success rate with a paired bootstrap 95 % interval (10,000 resamples,
fixed seed). An executed plan is a step whose report entry ran with planned parameters (the
report keeps each step's last attempt: a step counts once, with the parameters it last ran,
and a step whose last attempt was the heuristic fallback is no plan). An override is an
executed plan with ``parameter_source == "planner"`` whose
parameters, normalised to [-1, 1] on the cell's bounds, differ from the heuristic run's
parameters of the same step on the same cell by at least 0.1 in their largest component
(:func:`is_override`; the heuristic run's later steps start from its own scene, so after the
first step the reference is the heuristic's choice on a scene of the same seed); plans whose
step the heuristic run never executed have no reference and are counted apart. Reported: the
share of referenced plans that are overrides, and on the trials that contain one, the
method's success against the heuristic's with its paired interval. Mean plan time per
skill is over the steps whose last attempt was planned (their ``plan_time_s``).

Output: ``OUT/generalize.md`` (the tables, also printed) and ``OUT/generalize.json`` (every
trial's seed, method, success, item stowed, cause and first failing step's reason; the
summaries; the draw statistics; the command, commit and time).

Usage::

    python benchmarks/bench_generalize.py [--split tuning|test] [--first N]
        [--methods planned,heuristic,prior_none] [--jobs 2] [--out out/generalize]
        [--executive .venv/bin/executive]
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import shutil
import subprocess
import sys
import threading
import time
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

TEMPLATE_PATH = ROOT / "cell_configs" / "shelf_035.yaml"
CATALOG_PATH = ROOT / "cell_configs" / "catalog" / "objects.yaml"

SPLITS: dict[str, tuple[int, ...]] = {
    "tuning": tuple(range(0, 200)),
    "test": tuple(range(1000, 1060)),
}
METHODS = ("planned", "heuristic", "prior_none")
BASELINE = "heuristic"

# The distribution (the collection cell's ranges, cell_configs/collection.yaml).
SHELF_WIDTH_M = (0.18, 0.35)  # uniform
SHELF_OBJECT_COUNT = (2, 4)  # uniform over the integers, both ends included
CATALOG_ODDS = 0.5  # chance that an object is a catalog object rather than a random box
SHELF_BOX_SIZE_M = ((0.12, 0.03, 0.24), (0.20, 0.05, 0.30))  # min, max along x, y, z
SHELF_BOX_DENSITY_KG_M3 = (50.0, 300.0)
ITEM_BOX_SIZE_M = ((0.12, 0.24, 0.03), (0.20, 0.30, 0.05))
ITEM_BOX_DENSITY_KG_M3 = (100.0, 400.0)
DENSITY_FACTOR = (1.0, 2.0)  # uniform, one per cell: multiplies every random box's density range
TILT_DEG = (5.0, 30.0)  # every shelf object's tilt range
LEAN_SIDES = ("negative_y", "positive_y")  # even odds

MAX_INVALID_RATE = 0.10  # the suite's bar on redrawn (schema-invalid) draws
MAX_DRAWS_PER_CELL = 100  # a seed with no valid draw in this many is an error of the suite
MASS_ERROR_FRACTION = 0.2  # how wrong the masses the planner is told may be (model.mass_error_fraction)
OVERRIDE_MIN_CHANGE = 0.1  # largest normalised component ([-1, 1] scale) an override changes
BOOTSTRAP_RESAMPLES = 10_000
BOOTSTRAP_SEED = 0
EXECUTED_STATUSES = ("succeeded", "failed", "interrupted")

_print_lock = threading.Lock()


# -- drawing cells ---------------------------------------------------------------------------


@dataclass(frozen=True)
class DrawnCell:
    """One seed's cell of the suite.

    Attributes:
        seed: The cell's seed (its scene seed too).
        data: The cell file's content (``planned``'s).
        draws: Draws it took (1 when the first was valid).
        invalid_reasons: The first schema problem of each refused draw.
    """

    seed: int
    data: dict[str, Any]
    draws: int
    invalid_reasons: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        return f"gen_{self.seed}"

    def method_data(self, method: str) -> dict[str, Any]:
        """The cell file a method runs (``prior_none``: ``planner.prior: none``)."""
        if method != "prior_none":
            return self.data
        data = copy.deepcopy(self.data)
        data["cell_id"] = f"{self.name}_prior_none"
        data["description"] += "; planner.prior none"
        data["planner"]["prior"] = "none"
        return data

    def bounds(self) -> dict[str, dict[str, tuple[float, float]]]:
        """The cell's bounds: skill -> parameter -> (min, max)."""
        return {
            step["skill"]: {name: (float(low), float(high)) for name, (low, high) in step["bounds"].items()}
            for step in self.data["skills"]
        }


def load_template(path: Path = TEMPLATE_PATH) -> dict[str, Any]:
    """The template cell's data (shelf_035.yaml), its demonstration as an absolute path."""
    data = yaml.safe_load(path.read_text())
    if data.get("demonstration") is not None:
        data["demonstration"] = str((path.parent / data["demonstration"]).resolve())
    return data


def load_catalog(path: Path = CATALOG_PATH):
    """The object catalog by key (:class:`executive.config.catalog.CatalogObject`)."""
    from executive.config.loading import load_catalog as load

    return load(path)


def _rigid_keys(catalog, role: str) -> list[str]:
    return sorted(key for key, entry in catalog.items() if entry.role == role and not entry.deformable)


def _random_box(size_m, density_kg_m3, factor: float) -> dict[str, Any]:
    """A random box entry: the scene seed draws its size and density inside these ranges."""
    low, high = density_kg_m3
    return {
        "random_box": {
            "size_m": {"min": list(size_m[0]), "max": list(size_m[1])},
            "density_kg_m3": {"min": round(low * factor, 1), "max": round(high * factor, 1)},
        }
    }


def _object(
    rng: np.random.Generator, keys: list[str], size_m, density_kg_m3, factor: float
) -> dict[str, Any]:
    if rng.uniform() < CATALOG_ODDS:
        return {"catalog": keys[int(rng.integers(len(keys)))]}
    return _random_box(size_m, density_kg_m3, factor)


def draw_scene(seed: int, draw: int, catalog) -> dict[str, Any]:
    """One draw of a cell's scene parts (deterministic in ``seed`` and ``draw``).

    Returns:
        ``width_m``, ``density_factor``, ``shelf_objects`` (the cell file's section) and
        ``item`` (``table_item.object``).
    """
    rng = np.random.default_rng([seed, draw])
    width_m = round(float(rng.uniform(*SHELF_WIDTH_M)), 4)
    count = int(rng.integers(SHELF_OBJECT_COUNT[0], SHELF_OBJECT_COUNT[1] + 1))
    factor = round(float(rng.uniform(*DENSITY_FACTOR)), 3)
    shelf_keys, item_keys = _rigid_keys(catalog, "shelf"), _rigid_keys(catalog, "table")
    objects = [
        _object(rng, shelf_keys, SHELF_BOX_SIZE_M, SHELF_BOX_DENSITY_KG_M3, factor) for _ in range(count)
    ]
    lean = LEAN_SIDES[int(rng.integers(len(LEAN_SIDES)))]
    item = _object(rng, item_keys, ITEM_BOX_SIZE_M, ITEM_BOX_DENSITY_KG_M3, factor)
    return {
        "width_m": width_m,
        "density_factor": factor,
        "shelf_objects": {
            "objects": objects,
            "tilt_deg": {"min": TILT_DEG[0], "max": TILT_DEG[1]},
            "lean_towards": lean,
        },
        "item": item,
    }


def cell_data(seed: int, scene: dict[str, Any], template: dict[str, Any]) -> dict[str, Any]:
    """The template with its scene parts (shelf width, shelf objects, item) replaced."""
    data = copy.deepcopy(template)
    data["cell_id"] = f"gen_{seed}"
    count = len(scene["shelf_objects"]["objects"])
    data["description"] = (
        f"generalisation suite cell of seed {seed}: {scene['width_m']} m shelf, {count} objects, "
        f"density factor {scene['density_factor']}"
    )
    data["seed"] = seed
    data["shelf"]["width_m"] = scene["width_m"]
    data["shelf_objects"] = copy.deepcopy(scene["shelf_objects"])
    data["table_item"]["object"] = copy.deepcopy(scene["item"])
    data.setdefault("model", {})["mass_error_fraction"] = MASS_ERROR_FRACTION
    return data


def schema_problems(data: dict[str, Any], catalog) -> list[str]:
    """What the cell schema and its catalog rules refuse in ``data`` (empty: valid)."""
    from pydantic import ValidationError

    from executive.config.loading import catalog_problems, parse_data
    from executive.config.schema import CellConfig

    try:
        config = parse_data(CellConfig, data)
    except ValidationError as error:
        return [
            f"{'.'.join(str(part) for part in detail['loc'])}: {detail['msg']}"
            for detail in error.errors(include_url=False)
        ]
    return catalog_problems(config, catalog)


def draw_cell(seed: int, template: dict[str, Any], catalog) -> DrawnCell:
    """The suite's cell of ``seed``: the first valid draw (draw indices 0, 1, ...).

    Raises:
        RuntimeError: No valid draw in ``MAX_DRAWS_PER_CELL``.
    """
    reasons = []
    for draw in range(MAX_DRAWS_PER_CELL):
        data = cell_data(seed, draw_scene(seed, draw, catalog), template)
        problems = schema_problems(data, catalog)
        if not problems:
            return DrawnCell(seed=seed, data=data, draws=draw + 1, invalid_reasons=tuple(reasons))
        reasons.append(problems[0])
    raise RuntimeError(f"seed {seed}: no valid cell in {MAX_DRAWS_PER_CELL} draws ({reasons[-1]})")


def draw_statistics(cells: list[DrawnCell]) -> dict[str, Any]:
    """Draws, redraws and their rate against the bar; the refused draws by field."""
    draws = sum(cell.draws for cell in cells)
    invalid = draws - len(cells)
    fields = Counter(reason.split(":", 1)[0] for cell in cells for reason in cell.invalid_reasons)
    rate = invalid / draws if draws else 0.0
    return {
        "cells": len(cells),
        "draws": draws,
        "invalid": invalid,
        "invalid_rate": rate,
        "max_invalid_rate": MAX_INVALID_RATE,
        "within_bar": rate <= MAX_INVALID_RATE,
        "invalid_by_field": dict(fields.most_common()),
    }


class _CellDumper(yaml.SafeDumper):
    """Writes lists of numbers or strings on one line (``[0.12, 0.03, 0.24]``), as the shipped
    cell files do."""


def _represent_list(dumper: yaml.SafeDumper, values: list) -> yaml.Node:
    flow = all(isinstance(value, (int, float, str)) for value in values)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", values, flow_style=flow)


_CellDumper.add_representer(list, _represent_list)


def write_cell(folder: Path, name: str, data: dict[str, Any], header: str = "") -> Path:
    """Writes ``folder/NAME.yaml`` (the catalog copied beside it) and validates it with the
    project's loader.

    Raises:
        executive.config.loading.ConfigError: The written file is not a valid cell.
    """
    from executive.config.loading import CATALOG_RELATIVE_PATH, load_cell

    catalog = folder / CATALOG_RELATIVE_PATH
    if not catalog.exists():
        catalog.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(CATALOG_PATH, catalog)
    path = folder / f"{name}.yaml"
    body = yaml.dump(data, Dumper=_CellDumper, sort_keys=False, width=110, allow_unicode=True)
    text = (header + "\n" if header else "") + body
    if not path.exists() or path.read_text() != text:
        path.write_text(text)
    load_cell(path)
    return path


# -- reading reports -------------------------------------------------------------------------


# (class, words of the reason that mark it), first match wins; the reason is lower-cased.
REASON_CLASSES: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("verification", ("verification failed",)),
    ("interrupted", ("interrupted during",)),
    ("could not start", ("could not start",)),
    ("planning", ("planning failed", "heuristic failed", "parameters on the blackboard", "infeasible")),
    ("perception", ("perception",)),
    ("timeout", ("timed out", "exceeded t_skl", "time limit")),
    ("robot fault", (" hit ", "fault", "slipped", "grasp missed", "dropped", "contact")),
    ("unreachable", ("not reached",)),
)


def reason_class(reason: str | None) -> str | None:
    """A short class of a step's ``reason`` (see ``REASON_CLASSES``; ``other`` when none
    matches, None for no reason)."""
    if not reason:
        return None
    text = reason.lower()
    for name, words in REASON_CLASSES:
        if any(word in text for word in words):
            return name
    return "other"


def trial_report(payload: dict[str, Any]) -> dict[str, Any]:
    """The run report in what ``executive run --report`` wrote (a ``--trials`` wrapper's
    first trial, or a bare report)."""
    if "trials" in payload:
        if not payload["trials"]:
            raise ValueError("the trials report holds no trial")
        return payload["trials"][0]
    return payload


def failure_cause(report: dict[str, Any]) -> str | None:
    """Why a trial failed, from its report; None where it succeeded.

    ``scene`` (the report's ``error``: the scene could not be built; another error's kind
    likewise), ``interrupted``, ``SKILL: STATUS (CLASS)`` for the first step whose status is
    not ``succeeded`` (``CLASS`` from :func:`reason_class`, left out without a reason), or
    ``cell check`` when every step succeeded but the success check failed.
    """
    if report["success"]:
        return None
    if report.get("error"):
        return report["error"].split(":", 1)[0]
    if report.get("interrupted") is not None:
        return "interrupted"
    for step in report["steps"]:
        if step["status"] != "succeeded":
            kind = reason_class(step.get("reason"))
            return f"{step['skill']}: {step['status']}" + (f" ({kind})" if kind else "")
    return "cell check"


def first_failing_step(report: dict[str, Any]) -> dict[str, Any] | None:
    """The first step whose status is not ``succeeded``: its skill, status and reason."""
    for step in report["steps"]:
        if step["status"] != "succeeded":
            return {"skill": step["skill"], "status": step["status"], "reason": step.get("reason")}
    return None


def item_stowed(report: dict[str, Any]) -> bool:
    """The transport step's ``checks.stowed``; the item object's ``in_shelf`` where transport
    was not verified."""
    for step in report["steps"]:
        checks = step.get("checks") or {}
        if step["skill"] == "transport" and "stowed" in checks:
            return bool(checks["stowed"])
    item = next((obj for obj in report["objects"] if obj["role"] == "item"), None)
    return bool(item is not None and item["in_shelf"])


def executed_plans(report: dict[str, Any]) -> list[dict[str, Any]]:
    """The steps that executed with parameters from a plan (``parameter_source`` ``planner``
    or ``planner (kept the heuristic prior...)``)."""
    return [
        step
        for step in report["steps"]
        if step["status"] in EXECUTED_STATUSES
        and step.get("params") is not None
        and str(step.get("parameter_source") or "").startswith("planner")
    ]


def normalised_change(
    skill: str, params: dict[str, float], reference: dict[str, float], bounds: dict[str, tuple[float, float]]
) -> float:
    """The largest component of ``params - reference`` normalised to [-1, 1] on ``bounds``
    (:meth:`skills.parameter_spaces.ParameterSpace.to_normalised`)."""
    import torch

    from skills.parameter_spaces import ParameterSpace

    space = ParameterSpace.from_bounds(skill, bounds)
    planned = space.to_normalised(torch.tensor([params[name] for name in space.names], dtype=torch.float64))
    baseline = space.to_normalised(
        torch.tensor([reference[name] for name in space.names], dtype=torch.float64)
    )
    return float((planned - baseline).abs().max())


def is_override(
    step: dict[str, Any], heuristic_step: dict[str, Any] | None, bounds: dict[str, tuple[float, float]]
) -> bool | None:
    """Whether an executed plan overrode the heuristic: ``parameter_source == "planner"`` and
    a normalised change of at least ``OVERRIDE_MIN_CHANGE`` from the heuristic run's parameters
    of the same step. None where the heuristic run has no parameters for that step."""
    if heuristic_step is None or heuristic_step.get("params") is None:
        return None
    if step.get("parameter_source") != "planner":
        return False
    change = normalised_change(step["skill"], step["params"], heuristic_step["params"], bounds)
    return change >= OVERRIDE_MIN_CHANGE - 1e-12


def paired_bootstrap(
    values: list[float] | np.ndarray,
    baseline: list[float] | np.ndarray,
    *,
    resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> dict[str, Any]:
    """The mean paired difference ``values - baseline`` and its bootstrap 95 % interval
    (pairs resampled with replacement, percentile interval).

    Returns:
        ``pairs``, ``difference``, ``low``, ``high`` (None without pairs), ``excludes_zero``.
    """
    a, b = np.asarray(values, dtype=float), np.asarray(baseline, dtype=float)
    if a.shape != b.shape:
        raise ValueError(f"paired samples differ in length ({a.shape} vs {b.shape})")
    if a.size == 0:
        return {"pairs": 0, "difference": None, "low": None, "high": None, "excludes_zero": False}
    differences = a - b
    rng = np.random.default_rng(seed)
    means = differences[rng.integers(0, a.size, size=(resamples, a.size))].mean(axis=1)
    low, high = np.percentile(means, [2.5, 97.5])
    return {
        "pairs": int(a.size),
        "difference": float(differences.mean()),
        "low": float(low),
        "high": float(high),
        "excludes_zero": bool(low > 0 or high < 0),
    }


# -- trials ----------------------------------------------------------------------------------


@dataclass
class Trial:
    """One (cell, method) run and what its report says."""

    seed: int
    method: str
    cell_path: Path
    report_path: Path
    exit_code: int | None = None
    report: dict[str, Any] | None = field(default=None, repr=False)

    @property
    def name(self) -> str:
        return f"gen_{self.seed}_{self.method}"

    def record(self) -> dict[str, Any]:
        """The trial's row of ``generalize.json``."""
        if self.report is None:
            return {
                "seed": self.seed,
                "method": self.method,
                "success": False,
                "item_stowed": False,
                "cause": f"no report (exit {self.exit_code})",
                "error": None,
                "first_failing_step": None,
                "report": str(self.report_path),
            }
        return {
            "seed": self.seed,
            "method": self.method,
            "success": bool(self.report["success"]),
            "item_stowed": item_stowed(self.report),
            "cause": failure_cause(self.report),
            "error": self.report.get("error"),
            # NB: a scene that could not be built ran no step: its error says why.
            "first_failing_step": None if self.report.get("error") else first_failing_step(self.report),
            "report": str(self.report_path),
        }


def read_report(path: Path) -> dict[str, Any] | None:
    """The trial's run report at ``path``; None where there is none, or it was interrupted
    (so the trial runs again)."""
    if not path.exists():
        return None
    try:
        report = trial_report(json.loads(path.read_text()))
    except (ValueError, KeyError):
        return None
    return None if report.get("interrupted") is not None else report


def run_trial(trial: Trial, out: Path, executable: str, progress: dict[str, int]) -> Trial:
    """Runs one trial unless its report exists; prints its outcome with the progress count."""
    trial.report = read_report(trial.report_path)
    if trial.report is None:
        trial.report_path.parent.mkdir(parents=True, exist_ok=True)
        trial.report_path.unlink(missing_ok=True)  # an interrupted trial's report
        command = [
            executable,
            "run",
            str(trial.cell_path),
            "--trials",
            "1",
            "--report",
            str(trial.report_path),
        ]
        if trial.method == "heuristic":
            command.append("--heuristic")
        environment = {**os.environ, "OMP_NUM_THREADS": "1", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
        started = time.perf_counter()
        log_path = out / "logs" / f"{trial.name}.log"
        log_path.parent.mkdir(parents=True, exist_ok=True)
        with open(log_path, "w") as log:
            trial.exit_code = subprocess.run(
                command, cwd=ROOT, env=environment, stdout=log, stderr=subprocess.STDOUT, check=False
            ).returncode
        trial.report = read_report(trial.report_path)
        took = f" in {time.perf_counter() - started:.0f} s"
    else:
        took = " (report exists)"
    record = trial.record()
    verdict = "SUCCESS" if record["success"] else f"FAILED ({record['cause']})"
    with _print_lock:
        progress["done"] += 1
        print(
            f"[{progress['done']}/{progress['total']}] gen_{trial.seed} {trial.method}: {verdict}{took}",
            flush=True,
        )
    return trial


# -- summaries -------------------------------------------------------------------------------


def method_summary(trials: list[Trial]) -> dict[str, Any]:
    """Trials, successes, items stowed, counts per cause and mean plan time per skill."""
    records = [trial.record() for trial in trials]
    plan_times: dict[str, list[float]] = {}
    for trial in trials:
        for step in (trial.report or {}).get("steps", []):
            if step.get("plan_time_s") is not None:
                plan_times.setdefault(step["skill"], []).append(float(step["plan_time_s"]))
    causes = Counter(record["cause"] for record in records if not record["success"])
    return {
        "trials": len(records),
        "successes": sum(record["success"] for record in records),
        "items_stowed": sum(record["item_stowed"] for record in records),
        "causes": dict(sorted(causes.items(), key=lambda kv: (-kv[1], kv[0]))),
        "plan_time_s": {skill: float(np.mean(values)) for skill, values in plan_times.items()},
    }


def paired_success(trials: dict[tuple[int, str], Trial], method: str, seeds: list[int]) -> dict[str, Any]:
    """``method`` against the heuristic on the ``seeds`` both have: success rates and the
    paired bootstrap of their difference."""
    common = [seed for seed in seeds if (seed, method) in trials and (seed, BASELINE) in trials]
    values = [float(trials[(seed, method)].record()["success"]) for seed in common]
    baseline = [float(trials[(seed, BASELINE)].record()["success"]) for seed in common]
    return {
        "method": method,
        "baseline": BASELINE,
        "seeds": common,
        "success_rate": float(np.mean(values)) if common else None,
        "baseline_success_rate": float(np.mean(baseline)) if common else None,
        **paired_bootstrap(values, baseline),
    }


def override_summary(
    trials: dict[tuple[int, str], Trial], method: str, seeds: list[int], bounds: dict[int, dict]
) -> dict[str, Any]:
    """The method's executed plans against the heuristic run's parameters on the same cells:
    how many are overrides, and on the trials that contain one, success against the heuristic."""
    plans = referenced = overrides = 0
    with_override = []
    for seed in seeds:
        trial, heuristic = trials.get((seed, method)), trials.get((seed, BASELINE))
        if trial is None or trial.report is None:
            continue
        heuristic_steps = {
            step["skill"]: step for step in ((heuristic.report or {}).get("steps", []) if heuristic else [])
        }
        found = False
        for step in executed_plans(trial.report):
            plans += 1
            verdict = is_override(step, heuristic_steps.get(step["skill"]), bounds[seed][step["skill"]])
            if verdict is None:
                continue
            referenced += 1
            if verdict:
                overrides += 1
                found = True
        if found and heuristic is not None:
            with_override.append(seed)
    values = [float(trials[(seed, method)].record()["success"]) for seed in with_override]
    baseline = [float(trials[(seed, BASELINE)].record()["success"]) for seed in with_override]
    return {
        "method": method,
        "executed_plans": plans,
        "referenced_plans": referenced,
        "unreferenced_plans": plans - referenced,
        "overrides": overrides,
        "override_rate": overrides / referenced if referenced else None,
        "trials_with_override": with_override,
        "success_rate_with_override": float(np.mean(values)) if values else None,
        "baseline_success_rate_with_override": float(np.mean(baseline)) if baseline else None,
        **{f"paired_{key}": value for key, value in paired_bootstrap(values, baseline).items()},
    }


def _percent(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:.1f} %"


def _points(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:+.1f}"


def markdown(summary: dict[str, Any]) -> str:
    """The suite's tables: per method, the paired differences, the overrides, the draws."""
    seeds = summary["seeds"]
    lines = [
        f"# Generalisation suite: {summary['split']} split, {len(seeds)} cells (seeds {seeds[0]}-{seeds[-1]})"
        if seeds
        else "# Generalisation suite: no cells",
        "",
    ]
    draws = summary["draws"]
    lines += [
        f"Draws over the whole {summary['split']} split: {draws['draws']} for {draws['cells']} cells, "
        f"{draws['invalid']} refused by the cell schema and drawn again "
        f"({_percent(draws['invalid_rate'])}; the suite's bar is at most {_percent(draws['max_invalid_rate'])}: "
        f"{'within' if draws['within_bar'] else 'OVER the bar'}). Refused by field: "
        + (", ".join(f"{name} {count}" for name, count in draws["invalid_by_field"].items()) or "none")
        + ".",
        "",
    ]
    for method, row in summary["methods"].items():
        trials = row["trials"]
        lines += [f"## {method}", "", "| measure | trials | share |", "|---|---|---|"]
        lines.append(
            f"| success | {row['successes']}/{trials} | {_percent(row['successes'] / trials if trials else None)} |"
        )
        lines.append(
            f"| item stowed | {row['items_stowed']}/{trials} | "
            f"{_percent(row['items_stowed'] / trials if trials else None)} |"
        )
        for cause, count in row["causes"].items():
            lines.append(f"| failed: {cause} | {count} | {_percent(count / trials)} |")
        plan = ", ".join(f"{skill} {seconds:.1f}" for skill, seconds in row["plan_time_s"].items()) or "-"
        lines += [f"| mean plan time per skill, s | {plan} | |", ""]
    if summary["paired"]:
        lines += [
            "## Paired on the same cells (success rate difference, paired bootstrap 95 %)",
            "",
            "| comparison | cells | success | baseline success | difference, points | 95 % interval | excludes 0 |",
            "|---|---|---|---|---|---|---|",
        ]
        for row in summary["paired"]:
            lines.append(
                f"| {row['method']} - {row['baseline']} | {row['pairs']} | {_percent(row['success_rate'])} | "
                f"{_percent(row['baseline_success_rate'])} | {_points(row['difference'])} | "
                f"[{_points(row['low'])}, {_points(row['high'])}] | {'yes' if row['excludes_zero'] else 'no'} |"
            )
        lines.append("")
    if summary["overrides"]:
        lines += [
            f"## Overrides (a plan from the planner whose normalised parameters differ from the heuristic "
            f"run's by at least {OVERRIDE_MIN_CHANGE} in their largest component)",
            "",
            "| method | executed plans | with a heuristic reference | overrides | share | trials with one "
            "| success there | heuristic there | difference, points [95 %] |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for row in summary["overrides"]:
            lines.append(
                f"| {row['method']} | {row['executed_plans']} | {row['referenced_plans']} | {row['overrides']} | "
                f"{_percent(row['override_rate'])} | {len(row['trials_with_override'])} | "
                f"{_percent(row['success_rate_with_override'])} | "
                f"{_percent(row['baseline_success_rate_with_override'])} | "
                f"{_points(row['paired_difference'])} [{_points(row['paired_low'])}, {_points(row['paired_high'])}] |"
            )
        lines.append("")
    return "\n".join(lines)


def summarise(
    split: str,
    seeds: list[int],
    methods: list[str],
    trials: dict[tuple[int, str], Trial],
    cells: dict[int, DrawnCell],
    draws: dict[str, Any],
) -> dict[str, Any]:
    """Everything ``generalize.json`` holds but the trials and the provenance."""
    bounds = {seed: cell.bounds() for seed, cell in cells.items()}
    return {
        "split": split,
        "seeds": seeds,
        "draws": draws,
        "methods": {
            method: method_summary([trials[(seed, method)] for seed in seeds if (seed, method) in trials])
            for method in methods
        },
        "paired": [paired_success(trials, method, seeds) for method in methods if method != BASELINE]
        if BASELINE in methods
        else [],
        "overrides": [
            override_summary(trials, method, seeds, bounds) for method in methods if method != BASELINE
        ]
        if BASELINE in methods
        else [],
    }


def _commit() -> str | None:
    try:
        return subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


def _methods(text: str) -> list[str]:
    methods = [m.strip() for m in text.split(",") if m.strip()]
    unknown = [m for m in methods if m not in METHODS]
    if unknown or not methods:
        raise argparse.ArgumentTypeError(f"unknown methods {unknown}; choose from {', '.join(METHODS)}")
    return [m for m in METHODS if m in methods]


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1 (got {value})")
    return value


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--split", choices=sorted(SPLITS), default="test")
    parser.add_argument("--first", type=_positive, help="run only the first N cells of the split")
    parser.add_argument("--methods", type=_methods, default=list(METHODS), help=f"from {','.join(METHODS)}")
    parser.add_argument("--jobs", type=_positive, default=2, help="trials at a time (one process each)")
    parser.add_argument("--out", type=Path, default=ROOT / "out" / "generalize")
    parser.add_argument("--executive", default=str(ROOT / ".venv" / "bin" / "executive"))
    args = parser.parse_args(argv)

    template, catalog = load_template(), load_catalog()
    split_seeds = list(SPLITS[args.split])
    drawn = [draw_cell(seed, template, catalog) for seed in split_seeds]
    draws = draw_statistics(drawn)
    cells = {cell.seed: cell for cell in drawn[: args.first or len(drawn)]}
    seeds = list(cells)
    folder = args.out / "cells"
    trials: list[Trial] = []
    for seed, cell in cells.items():
        paths = {}
        for method in args.methods:
            variant = "prior_none" if method == "prior_none" else "planned"
            if variant not in paths:
                name = cell.name if variant == "planned" else f"{cell.name}_prior_none"
                rerun = f"executive run {folder / name}.yaml"
                header = (
                    f"# The generalisation suite's cell of seed {seed} (benchmarks/bench_generalize.py, "
                    f"draw index {cell.draws - 1}): shelf_035.yaml with its scene drawn"
                    + (", planner.prior none" if variant == "prior_none" else "")
                    + f".\n# Rerun: {rerun}"
                    + (" (the heuristic: add --heuristic)" if variant == "planned" else "")
                )
                paths[variant] = write_cell(folder, name, cell.method_data(method), header)
            trials.append(
                Trial(seed, method, paths[variant], args.out / "reports" / f"gen_{seed}_{method}.json")
            )
    print(
        f"{len(cells)} cells of the {args.split} split x {len(args.methods)} methods = {len(trials)} trials, "
        f"{args.jobs} at a time; cells in {folder}; invalid draws {_percent(draws['invalid_rate'])} of "
        f"{draws['draws']} over the split",
        flush=True,
    )
    progress = {"done": 0, "total": len(trials)}
    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        finished = list(pool.map(lambda trial: run_trial(trial, args.out, args.executive, progress), trials))
    by_key = {(trial.seed, trial.method): trial for trial in finished}
    summary = summarise(args.split, seeds, args.methods, by_key, cells, draws)
    table = markdown(summary)
    print(table)
    (args.out / "generalize.md").write_text(table + "\n")
    payload = {
        **summary,
        "trials": [trial.record() for trial in finished],
        "command": " ".join([Path(sys.argv[0]).name, *(sys.argv[1:] if argv is None else argv)]),
        "commit": _commit(),
        "finished_at": datetime.now(UTC).isoformat(timespec="seconds"),
    }
    from executive.cell.report import write_json_atomically  # the project's atomic writer

    write_json_atomically(args.out / "generalize.json", payload)  # a reader never sees half a file
    missing = [trial.name for trial in finished if trial.report is None]
    if missing:
        print(f"trials without a report (see OUT/logs): {missing}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
