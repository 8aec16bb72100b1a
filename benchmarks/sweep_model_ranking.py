"""Does a sweep model rank candidates as the simulator does? A committed candidate set, executed.

The protocol, on shelf_035 (``cell_configs/shelf_035.yaml``), seeds 0-11:

- Candidates: per seed, the planner's own draw (:func:`models.planning.optimisers.random_candidates`
  with 40 candidates, ``torch.Generator().manual_seed(seed)``, the cell's heuristic prior
  and ``first=True``: candidate 0 is the heuristic, 1-19 Gaussian around it and 20-39
  uniform at the cell's ``prior_fraction`` 0.5; source ``prior_draw``) and 160 candidates uniform in the
  normalised box [-1, 1]^D (``torch.Generator().manual_seed(1000 + seed)``; source
  ``uniform``). Stored normalised, rounded to 1e-9; the physical parameters beside them are
  ``space.to_physical`` of the stored values (rounded to 1e-9 for reading). The file is
  committed: ``benchmarks/data/sweep_ranking_candidates.json``.
- Outcomes: each candidate executed once in the simulator from the same physics snapshot
  of its seed's settled start scene. Per candidate: the execution state, each object's
  final pose and its success-check verdict (:func:`executive.success_check.check_success`:
  tilt in deg, corner protrusion in m, upright, in_shelf). ``success``: every shelf object
  (role ``shelf``; the table item is not judged) upright within the cell's
  ``success.max_tilt_deg`` and inside within ``success.in_shelf_margin_m``. A candidate the
  simulator could not run is state ``error``, no objects, not a success.
- Score: per checkpoint set (one model, or an ensemble whose predicted cost is the mean over
  members plus ``--spread-weight`` x their standard deviation, numpy's population std), the
  predicted cost of every candidate under ``--cost``. The heuristic (candidate 0) is
  excluded from the pick, the AUC and the rank below; cost ties are broken at random
  (``numpy.random.default_rng(seed)``). Per seed: (a) the model's pick (argmin of the
  predicted cost) and whether it succeeded; (b) the ROC AUC of the predicted cost for
  success (lower cost = predicted success), on seeds with at least 3 successes and 3
  failures, else ``n/a (k successes)``; (c) the rank (1 = best) of the first real success
  when the candidates are ordered by the real outcome's cost (the same cost on the real final
  particles: each member problem's local particles placed at the stored final poses of all
  objects, the item included; averaged over members; infinite for an ``error``); the
  successes; whether the heuristic succeeded. Summaries for seeds 0-5 and 6-11 separately:
  the picks that succeed, the seeds (of those with a success) whose real cost ranks a success
  first, the AUCs and the seeds without one. The figure (PNG, matplotlib) plots per candidate the
  predicted final tilt of the worst shelf object (the members' mean per object) against the
  real one, coloured by real success, one panel per checkpoint set; ``--json`` writes the
  tables, the summaries and each candidate's costs and tilts.

Usage:
  .venv/bin/python benchmarks/sweep_model_ranking.py candidates --out benchmarks/data/sweep_ranking_candidates.json
  .venv/bin/python benchmarks/sweep_model_ranking.py sim --candidates benchmarks/data/sweep_ranking_candidates.json \\
      --out benchmarks/data/sweep_ranking_outcomes.json --workers 2 [--seeds 0-11] [--limit N]
  .venv/bin/python benchmarks/sweep_model_ranking.py score --outcomes benchmarks/data/sweep_ranking_outcomes.json \\
      --checkpoints A.pt [B.pt ...] [--checkpoints C.pt ...] [--cost keyframe|success] \\
      [--spread-weight 1.0] [--figure out/ranking.png] [--json out/ranking.json]

``candidates`` is deterministic (the same candidates on every run). ``sim`` executes the
seeds in parallel (one simulator per worker process) and rewrites ``--out`` atomically after
every finished seed; a rerun skips the seeds already complete there and redoes a half-finished
one. ``--limit N`` executes only the first N candidates of each seed (a trial). Each
``--checkpoints`` group is one checkpoint set (a table, a summary and a figure panel each).
Bad input (a missing or malformed file, seeds not in it) is one ``error:`` line, exit 2.
"""

from __future__ import annotations

import argparse
import datetime
import hashlib
import json
import math
import os
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

# NB: torch, the simulator and the models are imported inside the commands, so that the unit
# test of the pure scoring functions below imports this module in well under a second.

CELL = "cell_configs/shelf_035.yaml"
SKILL = "sweep"
SEEDS = "0-11"
PRIOR_DRAWS = 40  # the planner's first batch: candidate 0 the heuristic, the cell's prior
UNIFORM_DRAWS = 160  # uniform in the normalised box
UNIFORM_SEED_OFFSET = 1000  # the uniform draws' generator: seed + this
HEURISTIC_INDEX = 0
NORMALISED_DECIMALS = 9  # the stored candidates (1e-9 of the half-range)
POSE_DECIMALS = 7  # stored final poses: 0.1 um, 1e-7 of a unit quaternion
GROUPS = ((0, 5), (6, 11))  # summarised separately (first and last seed)
MINIMUM_PER_CLASS = 3  # successes and failures an AUC needs
BATCH = 256  # candidates per model call
CANDIDATES_FORMAT = "sweep-ranking-candidates/1"
OUTCOMES_FORMAT = "sweep-ranking-outcomes/1"
START_TOLERANCE_M = 1e-3  # the start scene must match the candidate file's this closely


class RankingInputError(Exception):
    """Bad input: one line naming the file or flag."""


# -- pure scoring -----------------------------------------------------------------------------


def order_by_cost(costs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Indices of ``costs`` (N,) from lowest to highest, ties in a random order drawn from ``rng``
    (NaN last)."""
    costs = np.asarray(costs, dtype=float)
    return np.lexsort((rng.permutation(len(costs)), np.where(np.isnan(costs), np.inf, costs)))


def _kept(count: int, excluded: Sequence[int]) -> np.ndarray:
    return np.setdiff1d(np.arange(count), np.asarray(excluded, dtype=int))


def model_pick(
    costs: np.ndarray, rng: np.random.Generator, excluded: Sequence[int] = (HEURISTIC_INDEX,)
) -> int:
    """The index (into ``costs`` (N,)) of the lowest cost outside ``excluded``, ties at random.

    Raises:
        ValueError: Every candidate is excluded.
    """
    kept = _kept(len(costs), excluded)
    if len(kept) == 0:
        raise ValueError("no candidate left to pick")
    return int(kept[order_by_cost(np.asarray(costs)[kept], rng)[0]])


def roc_auc(costs: np.ndarray, success: np.ndarray) -> float:
    """ROC AUC of ``-costs`` (N,) as a score for ``success`` (N,) bool: the probability that a
    random success costs less than a random failure, ties counted half.

    Raises:
        ValueError: ``success`` lacks one of the two classes.
    """
    success = np.asarray(success, dtype=bool)
    positives, negatives = int(success.sum()), int((~success).sum())
    if positives == 0 or negatives == 0:
        raise ValueError("an AUC needs successes and failures")
    costs = np.asarray(costs, dtype=float)
    succeeded, failed = costs[success][:, None], costs[~success][None, :]  # every pair, as in its definition
    return float(((succeeded < failed) + 0.5 * (succeeded == failed)).mean())


def auc_or_reason(
    costs: np.ndarray,
    success: np.ndarray,
    excluded: Sequence[int] = (HEURISTIC_INDEX,),
    minimum: int = MINIMUM_PER_CLASS,
) -> float | str:
    """:func:`roc_auc` over the candidates outside ``excluded``, or ``"n/a (k successes)"``
    where fewer than ``minimum`` of them succeed or fewer than ``minimum`` fail."""
    kept = _kept(len(costs), excluded)
    labels = np.asarray(success, dtype=bool)[kept]
    successes = int(labels.sum())
    if successes < minimum or len(labels) - successes < minimum:
        return f"n/a ({successes} successes)"
    return roc_auc(np.asarray(costs, dtype=float)[kept], labels)


def first_success_rank(
    costs: np.ndarray,
    success: np.ndarray,
    rng: np.random.Generator,
    excluded: Sequence[int] = (HEURISTIC_INDEX,),
) -> int | None:
    """The rank (1 = lowest cost) of the first success among the candidates outside
    ``excluded`` ordered by ``costs`` (N,), ties at random; None without a success."""
    kept = _kept(len(costs), excluded)
    labels = np.asarray(success, dtype=bool)[kept][order_by_cost(np.asarray(costs)[kept], rng)]
    hits = np.flatnonzero(labels)
    return int(hits[0]) + 1 if len(hits) else None


def ensemble_costs(member_costs: np.ndarray, spread_weight: float) -> np.ndarray:
    """An ensemble's predicted costs (N,) from its members' (K, N): mean + ``spread_weight`` x
    population standard deviation (a single member: its own costs)."""
    member_costs = np.asarray(member_costs, dtype=float)
    return member_costs.mean(0) + spread_weight * member_costs.std(0)


def score_seed(seed: int, predicted_cost: np.ndarray, real_cost: np.ndarray, success: np.ndarray) -> dict:
    """One seed's verdict (heuristic excluded; ties broken by ``default_rng(seed)``, the pick's
    draw first, then the real cost's).

    Args:
        seed: The scene seed (also the tie-breaking seed).
        predicted_cost: (N,) the model's cost of each candidate, candidate 0 the heuristic.
        real_cost: (N,) the same cost of each candidate's real outcome.
        success: (N,) bool, each candidate's real success.
    """
    rng = np.random.default_rng(seed)
    success = np.asarray(success, dtype=bool)
    pick = model_pick(predicted_cost, rng)
    kept = _kept(len(success), (HEURISTIC_INDEX,))
    return {
        "seed": seed,
        "candidates": len(kept),
        "successes": int(success[kept].sum()),
        "heuristic_success": bool(success[HEURISTIC_INDEX]),
        "pick": pick,
        "pick_success": bool(success[pick]),
        "auc": auc_or_reason(predicted_cost, success),
        "first_success_rank_by_real_cost": first_success_rank(real_cost, success, rng),
    }


def summarise(rows: list[dict], groups: Sequence[tuple[int, int]] = GROUPS) -> list[dict]:
    """Per group of seeds (first, last) that has rows: picks that succeed, seeds (with a success)
    whose real cost ranks a success first, the AUCs and the seeds without one."""
    summaries = []
    for first, last in groups:
        chosen = [row for row in rows if first <= row["seed"] <= last]
        if not chosen:
            continue
        with_success = [row for row in chosen if row["successes"] > 0]
        aucs = {row["seed"]: row["auc"] for row in chosen if not isinstance(row["auc"], str)}
        summaries.append(
            {
                "group": [first, last],
                "seeds": [row["seed"] for row in chosen],
                "picks_succeed": sum(row["pick_success"] for row in chosen),
                "real_cost_ranks_success_first": sum(
                    row["first_success_rank_by_real_cost"] == 1 for row in with_success
                ),
                "seeds_with_success": len(with_success),
                "auc_by_seed": aucs,
                "auc_min": min(aucs.values()) if aucs else None,
                "auc_not_applicable": {
                    row["seed"]: row["auc"] for row in chosen if isinstance(row["auc"], str)
                },
            }
        )
    return summaries


# -- input and output -------------------------------------------------------------------------


def parse_seeds(text: str) -> list[int]:
    """``"0-11"`` or ``"0,3,5"`` to a list of non-negative seeds."""
    try:
        first, dash, last = text.partition("-")
        seeds = list(range(int(first), int(last) + 1)) if dash else [int(s) for s in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"seeds: expected FIRST-LAST or a,b,c, got {text!r}") from None
    if not seeds or min(seeds) < 0:
        raise argparse.ArgumentTypeError(f"seeds: expected non-negative seeds, got {text!r}")
    return seeds


def _read_json(path: str, expected_format: str) -> dict:
    try:
        with open(path) as handle:
            document = json.load(handle)
    except FileNotFoundError:
        raise RankingInputError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as error:
        raise RankingInputError(f"{path}: cannot be read ({error})") from None
    except json.JSONDecodeError as error:
        raise RankingInputError(f"{path}: not JSON (line {error.lineno}: {error.msg})") from None
    if not isinstance(document, dict) or document.get("format") != expected_format:
        raise RankingInputError(f"{path}: not a {expected_format} file")
    if not isinstance(document.get("seeds"), list) or not document["seeds"]:
        raise RankingInputError(f"{path}: no seeds")
    names = document.get("parameter_names")
    if not isinstance(names, list) or not names:
        raise RankingInputError(f"{path}: no parameter_names")
    for position, entry in enumerate(document["seeds"]):
        _check_entry(entry, len(names), expected_format, f"{path}: seeds[{position}]")
    return document


def _check_entry(entry: Any, dimension: int, expected_format: str, where: str) -> None:
    """Raises :class:`RankingInputError` naming the first field of one seed's entry that a
    command cannot read."""

    def fail(field: str, what: str) -> None:
        raise RankingInputError(f"{where}.{field}: {what}")

    if not isinstance(entry, dict):
        raise RankingInputError(f"{where}: expected an object")
    if not isinstance(entry.get("seed"), int) or entry["seed"] < 0:
        fail("seed", "expected a non-negative integer")
    starts = entry.get("start_objects")
    if not isinstance(starts, list) or not all(
        isinstance(obj, dict)
        and isinstance(obj.get("name"), str)
        and _is_vector(obj.get("position_in_world_m"), 3)
        for obj in starts
    ):
        fail("start_objects", "expected objects with a name and position_in_world_m")
    if expected_format == CANDIDATES_FORMAT:
        normalised, source = entry.get("normalised"), entry.get("source")
        if (
            not isinstance(normalised, list)
            or not normalised
            or not all(_is_vector(v, dimension) for v in normalised)
        ):
            fail("normalised", f"expected candidates of {dimension} numbers")
        if not isinstance(source, list) or len(source) != len(normalised):
            fail("source", "expected one source per candidate")
        return
    outcomes = entry.get("outcomes")
    if not isinstance(outcomes, list):
        fail("outcomes", "expected a list")
    for index, record in enumerate(outcomes):
        field = f"outcomes[{index}]"
        if not isinstance(record, dict) or not _is_vector(record.get("normalised"), dimension):
            fail(field, f"expected normalised parameters of {dimension} numbers")
        if not isinstance(record.get("success"), bool) or not isinstance(record.get("source"), str):
            fail(field, "expected a success flag and a source")
        objects = record.get("objects")
        if objects is None:
            continue
        if not isinstance(objects, list) or not all(
            isinstance(obj, dict)
            and isinstance(obj.get("name"), str)
            and obj.get("role") in ("shelf", "item")
            and _is_vector(obj.get("position_in_world_m"), 3)
            and _is_vector(obj.get("quaternion_wxyz_in_world"), 4)
            and isinstance(obj.get("tilt_deg"), (int, float))
            for obj in objects
        ):
            fail(f"{field}.objects", "expected objects with a name, role, pose and tilt_deg")


def _is_vector(value: Any, length: int) -> bool:
    return (
        isinstance(value, list)
        and len(value) == length
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)
    )


def _write_json(document: dict, path: str) -> None:
    """Writes ``document`` to ``path`` atomically (a temporary file beside it, then a rename),
    one candidate per line."""
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    descriptor, temporary = tempfile.mkstemp(dir=folder, prefix=".sweep_ranking.", suffix=".json")
    try:
        with os.fdopen(descriptor, "w") as handle:
            handle.write(_compact_json(document) + "\n")
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temporary, 0o666 & ~umask)  # mkstemp's 0600 is for secrets; this is a result
        os.replace(temporary, path)
    except BaseException:
        os.unlink(temporary)
        raise


def _compact_json(value: Any, indent: int = 0, width: int = 400) -> str:
    """JSON with a dict or list on one line where that fits in ``width`` characters, and every
    list of numbers or strings on one line."""
    flat = json.dumps(value)
    scalars = isinstance(value, list) and not any(isinstance(item, (dict, list)) for item in value)
    if len(flat) <= width or scalars or not isinstance(value, (dict, list)) or not value:
        return flat
    pad, inner = " " * indent, " " * (indent + 1)
    if isinstance(value, dict):
        items = [
            f"{inner}{json.dumps(str(key))}: {_compact_json(item, indent + 1, width)}"
            for key, item in value.items()
        ]
        return "{\n" + ",\n".join(items) + "\n" + pad + "}"
    items = [inner + _compact_json(item, indent + 1, width) for item in value]
    return "[\n" + ",\n".join(items) + "\n" + pad + "]"


def _provenance(**extra: Any) -> dict:
    """The command, date and commit (read-only git) that produced an output."""

    def git(*arguments: str) -> str:
        try:
            return subprocess.run(
                ["git", "--no-optional-locks", *arguments], capture_output=True, text=True, check=True
            ).stdout.strip()
        except (OSError, subprocess.CalledProcessError):
            return "unknown"

    return {
        "command": " ".join([".venv/bin/python", *sys.argv]),
        "cell": CELL,
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "commit": git("rev-parse", "HEAD"),
        "uncommitted_changes": bool(git("status", "--porcelain", "--untracked-files=no")),
        **extra,
    }


def _sha256(path: str) -> str:
    with open(path, "rb") as handle:
        return hashlib.sha256(handle.read()).hexdigest()


def candidates_digest(document: dict) -> str:
    """SHA-256 of a candidate file's seeds (not its provenance: a redrawn file with the same
    candidates resumes the same outcomes)."""
    return hashlib.sha256(json.dumps(document["seeds"], sort_keys=True).encode()).hexdigest()


def _pose_entries(scene) -> list[dict]:
    """Each dynamic object's name, role and pose, rounded for storage."""
    return [
        {
            "name": obj.name,
            "role": obj.role,
            "position_in_world_m": [round(float(v), POSE_DECIMALS) for v in obj.position_in_world_m],
            "quaternion_wxyz_in_world": [
                round(float(v), POSE_DECIMALS) for v in obj.quaternion_wxyz_in_world
            ],
        }
        for obj in scene.objects
    ]


def _check_start(entry: dict, scene, where: str) -> None:
    """Raises :class:`RankingInputError` unless ``scene``'s objects stand where ``entry``'s
    start scene had them (the cell changed since the candidates were drawn)."""
    stored = {obj["name"]: obj for obj in entry["start_objects"]}
    for obj in scene.objects:
        if obj.name not in stored or not np.allclose(
            obj.position_in_world_m, stored[obj.name]["position_in_world_m"], atol=START_TOLERANCE_M
        ):
            raise RankingInputError(
                f"{where}: seed {entry['seed']}: the cell's start scene differs from the candidate file's "
                f"({obj.name}); draw the candidates again"
            )


def _open_seed(cell, seed: int):
    """The cell open on ``seed``'s settled start scene (the same procedure in every command)."""
    from executive.cell.open import open_cell

    session = open_cell(cell, seed)
    try:
        session.reset(seed)
    except BaseException:
        session.close()
        raise
    return session


def _problem(cell, demonstration, models, session):
    """The planner and the sweep's planning problem of the session's current scene."""
    from executive.cell.planning import SkillPlanner
    from executive.cell.skills import CellSkills

    skills = CellSkills(cell, session.robot, session.ground_truth)
    planner = SkillPlanner(cell, skills, demonstration, models)
    return planner, planner.problem(SKILL, session.ground_truth())


# -- candidates -------------------------------------------------------------------------------


def draw_candidates(seeds: list[int], out: str) -> None:
    """Writes the candidate file of ``seeds`` to ``out`` (the module docstring)."""
    import torch

    from executive.cell.planning import load_planner_parts
    from executive.config.loading import load_cell
    from models.planning.optimisers import random_candidates

    cell = load_cell(CELL)
    demonstration, models, _ = load_planner_parts(cell)
    entries, space = [], None
    for seed in seeds:
        with _open_seed(cell, seed) as session:
            planner, parts = _problem(cell, demonstration, models, session)
            space = parts.problem.space
            dimension = len(space.names)
            prior = planner.prior(parts)
            drawn = random_candidates(
                PRIOR_DRAWS, dimension, torch.Generator().manual_seed(seed), prior, first=True
            )
            uniform = (
                torch.rand(
                    UNIFORM_DRAWS,
                    dimension,
                    generator=torch.Generator().manual_seed(UNIFORM_SEED_OFFSET + seed),
                    dtype=torch.float64,
                )
                * 2
                - 1
            )
            normalised = torch.cat([drawn, uniform]).numpy().round(NORMALISED_DECIMALS)
            physical = space.to_physical(torch.from_numpy(normalised)).numpy().round(NORMALISED_DECIMALS)
            entries.append(
                {
                    "seed": seed,
                    "prior_generator_seed": seed,
                    "uniform_generator_seed": UNIFORM_SEED_OFFSET + seed,
                    "heuristic_index": HEURISTIC_INDEX,
                    "start_objects": _pose_entries(session.ground_truth()),
                    "source": ["prior_draw"] * PRIOR_DRAWS + ["uniform"] * UNIFORM_DRAWS,
                    "normalised": normalised.tolist(),
                    "physical": {name: physical[:, i].tolist() for i, name in enumerate(space.names)},
                }
            )
        print(f"seed {seed}: {len(normalised)} candidates", file=sys.stderr)
    config = cell.config.planner
    document = {
        "format": CANDIDATES_FORMAT,
        "provenance": _provenance(),
        "skill": SKILL,
        "parameter_names": list(space.names),
        "bounds": {name: [low, high] for name, low, high in space.bounds},
        "prior": {"fraction": config.prior_fraction, "spread": config.prior_spread},
        "seeds": entries,
    }
    _write_json(document, out)
    print(f"{out}: {len(entries)} seeds, {os.path.getsize(out) / 1024:.0f} KiB", file=sys.stderr)


# -- sim --------------------------------------------------------------------------------------

_WORKER: dict[str, Any] = {}  # the forked workers' cell, candidate file and shared counter


def _execute_seed(task: tuple[dict, int]) -> dict:
    """Executes the first ``limit`` candidates of one seed's entry; returns its outcomes."""
    import torch

    from executive.backends.session import SimulationError
    from executive.cell.skills import CellSkills
    from executive.success_check import check_success
    from skills.parameter_spaces import ParameterError

    entry, limit = task
    cell, counter = _WORKER["cell"], _WORKER["counter"]
    success_config = cell.config.success
    outcomes = []
    with _open_seed(cell, entry["seed"]) as session:
        _check_start(entry, session.ground_truth(), _WORKER["candidates_path"])
        bounds = {
            name: [low, high]
            for name, low, high in CellSkills(cell, session.robot, session.ground_truth).space(SKILL).bounds
        }
        if bounds != _WORKER["bounds"]:
            raise RankingInputError(
                f"{_WORKER['candidates_path']}: drawn within the bounds {_WORKER['bounds']}, the cell's are "
                f"{bounds}; draw the candidates again"
            )
        start = session.snapshot()
        for index, normalised in enumerate(entry["normalised"][:limit]):
            session.restore(start)  # a new robot: the skills read it below
            skills = CellSkills(cell, session.robot, session.ground_truth)
            space = skills.space(SKILL)
            vector = space.to_physical(torch.tensor(normalised, dtype=torch.float64))
            parameters = {name: float(value) for name, value in zip(space.names, vector)}
            record: dict[str, Any] = {
                "index": index,
                "source": entry["source"][index],
                "normalised": normalised,
            }
            try:
                outcome = skills.execute(SKILL, parameters)
            except (SimulationError, ParameterError) as error:
                record.update(state="error", reason=str(error).splitlines()[0], success=False, objects=None)
            else:
                scene = session.ground_truth()
                report = check_success(
                    scene,
                    max_tilt_deg=success_config.max_tilt_deg,
                    in_shelf_margin_m=success_config.in_shelf_margin_m,
                )
                objects = _pose_entries(scene)
                for obj, verdict in zip(objects, report.objects):
                    obj.update(
                        tilt_deg=round(verdict.tilt_deg, 4),
                        protrusion_m=round(verdict.protrusion_m, POSE_DECIMALS),
                        upright=verdict.upright,
                        in_shelf=verdict.in_shelf,
                    )
                judged = [v for obj, v in zip(objects, report.objects) if obj["role"] == "shelf"]
                record.update(
                    state=outcome.state.value,
                    reason=outcome.reason or "",
                    success=bool(judged) and all(v.success for v in judged),
                    objects=objects,
                )
            outcomes.append(record)
            with counter.get_lock():
                counter.value += 1
    return {"seed": entry["seed"], "start_objects": entry["start_objects"], "outcomes": outcomes}


def _worker_init() -> None:
    import torch

    torch.set_num_threads(1)


def simulate(
    candidates_path: str, out: str, workers: int, seeds: list[int] | None, limit: int | None
) -> None:
    """Executes the candidates of ``seeds`` (default: all in the file) into ``out`` (the module
    docstring), resuming from the seeds already complete there."""
    from multiprocessing import TimeoutError, get_context

    from tqdm import tqdm

    from executive.config.loading import load_cell

    document = _read_json(candidates_path, CANDIDATES_FORMAT)
    by_seed = {entry["seed"]: entry for entry in document["seeds"]}
    seeds = sorted(by_seed) if seeds is None else seeds
    missing = [seed for seed in seeds if seed not in by_seed]
    if missing:
        raise RankingInputError(
            f"--seeds: {missing} not in {candidates_path} (it holds {min(by_seed)}-{max(by_seed)})"
        )
    digest = candidates_digest(document)
    done: dict[int, dict] = {}
    earlier_runs: list[dict] = []
    if os.path.exists(out):
        previous = _read_json(out, OUTCOMES_FORMAT)
        if previous.get("candidates_digest") != digest:
            raise RankingInputError(f"{out}: written from another candidate file; choose another --out")
        done = {entry["seed"]: entry for entry in previous["seeds"]}
        earlier_runs = [*previous.get("earlier_runs", []), previous.get("provenance")]
    expected = {seed: len(by_seed[seed]["normalised"][:limit]) for seed in seeds}
    pending = [seed for seed in seeds if len(done.get(seed, {}).get("outcomes", ())) < expected[seed]]
    cell = load_cell(CELL)
    output = {
        "format": OUTCOMES_FORMAT,
        "provenance": _provenance(candidates=candidates_path, workers=workers, limit=limit),
        "earlier_runs": earlier_runs,  # the provenance of the runs this one resumed
        "candidates_digest": digest,  # candidates_digest of the candidate file
        "skill": SKILL,
        "parameter_names": document["parameter_names"],
        "success": {
            "max_tilt_deg": cell.config.success.max_tilt_deg,
            "in_shelf_margin_m": cell.config.success.in_shelf_margin_m,
        },
        "seeds": [],
    }

    def save() -> None:
        output["seeds"] = [done[seed] for seed in sorted(done)]
        _write_json(output, out)

    skipped = sorted(set(seeds) - set(pending))
    if skipped:
        print(f"{out}: seeds {skipped} already complete, skipped", file=sys.stderr)
    if not pending:
        return
    context = get_context("fork")
    _WORKER.update(
        cell=cell,
        counter=context.Value("i", 0),
        candidates_path=candidates_path,
        bounds=document.get("bounds"),
    )
    tasks = [(by_seed[seed], limit) for seed in pending]
    total = sum(expected[seed] for seed in pending)
    with (
        context.Pool(min(workers, len(tasks)), initializer=_worker_init) as pool,
        tqdm(total=total, desc="candidates", unit="candidate") as bar,
    ):
        results = pool.imap_unordered(_execute_seed, tasks)
        finished = 0
        while finished < len(tasks):
            try:
                result = results.next(timeout=0.5)
            except TimeoutError:
                pass
            else:
                finished += 1
                done[result["seed"]] = result
                save()
                successes = sum(o["success"] for o in result["outcomes"])
                bar.write(
                    f"seed {result['seed']}: {successes}/{len(result['outcomes'])} candidates succeeded"
                )
            bar.n = _WORKER["counter"].value
            bar.refresh()


# -- score ------------------------------------------------------------------------------------


def real_particles(records: list[dict], names: Sequence[str], local_m: np.ndarray) -> np.ndarray:
    """The real final particles of executed candidates, each object's local particles placed
    at its stored final pose.

    Args:
        records: N candidates' outcomes, each with ``objects`` (name, final pose).
        names: The M objects in the problem's order.
        local_m: (M, P, 3) each object's particles in its own frame.

    Returns:
        (N, M, P, 3), world frame.
    """
    from skills.geometry.rotations import quaternion_to_matrix

    particles = np.empty((len(records), *local_m.shape))
    for i, record in enumerate(records):
        poses = {obj["name"]: obj for obj in record["objects"]}
        position = np.array([poses[name]["position_in_world_m"] for name in names])  # (M, 3)
        rotation = quaternion_to_matrix(np.array([poses[name]["quaternion_wxyz_in_world"] for name in names]))
        particles[i] = position[:, None, :] + np.einsum("mij,mpj->mpi", rotation, local_m)
    return particles


def _member_costs(model, problem, normalised, records) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One model's predicted costs (N,), predicted tilts (N, M, deg) and the real outcomes'
    costs (N,) under ``problem`` (inf where a candidate left no final scene)."""
    import torch

    from models.planning.costs import outcome_costs, predicted_outcomes

    costs, tilts = [], []
    real_cost = np.full(len(records), np.inf)
    executed = [i for i, record in enumerate(records) if record["objects"] is not None]
    local_m = problem.scene.object_local_particles.double().numpy()
    with torch.no_grad():
        for start in range(0, len(normalised), BATCH):
            predicted = predicted_outcomes(model, problem, normalised[start : start + BATCH])
            costs.append(predicted.cost.double().numpy())
            tilts.append(predicted.tilt_deg.double().numpy())
        for start in range(0, len(executed), BATCH):
            chosen = executed[start : start + BATCH]
            particles = real_particles([records[i] for i in chosen], problem.scene.names, local_m)
            real_cost[chosen] = (
                outcome_costs(torch.tensor(particles, dtype=torch.float32), problem).double().numpy()
            )
    return np.concatenate(costs), np.concatenate(tilts), real_cost


def score(
    outcomes_path: str,
    checkpoint_sets: list[list[str]],
    cost: str,
    spread_weight: float,
    figure: str | None,
    json_path: str | None,
) -> None:
    """Scores every checkpoint set on the stored outcomes (the module docstring): prints a
    table per seed and the summaries, writes ``json_path`` and ``figure`` where given."""
    import dataclasses

    import torch

    from executive.cell.planning import load_planner_parts
    from executive.config.loading import load_cell
    from models.dynamics.training import TrainingError, load_model

    document = _read_json(outcomes_path, OUTCOMES_FORMAT)
    cell = load_cell(CELL)
    demonstration, models, _ = load_planner_parts(cell)
    members = {}
    for path in {path for paths in checkpoint_sets for path in paths}:
        try:
            members[path] = load_model(path, test_error=False)
        except TrainingError as error:
            raise RankingInputError(f"--checkpoints: {str(error).splitlines()[0]}") from None
    results = [{"checkpoints": paths, "rows": [], "candidates": {}} for paths in checkpoint_sets]
    for entry in document["seeds"]:
        seed, records = entry["seed"], entry["outcomes"]
        if len(records) < 2:
            print(f"seed {seed}: {len(records)} candidate(s) executed, skipped", file=sys.stderr)
            continue
        normalised = torch.tensor([record["normalised"] for record in records], dtype=torch.float64)
        success = np.array([record["success"] for record in records])
        real_tilt = np.array(
            [
                max(obj["tilt_deg"] for obj in record["objects"] if obj["role"] == "shelf")
                if record["objects"]
                else np.nan
                for record in records
            ]
        )
        with _open_seed(cell, seed) as session:
            _check_start(entry, session.ground_truth(), outcomes_path)
            problems = {}
            for path, model in members.items():
                _, parts = _problem(cell, demonstration, dict(models, sweep=model), session)
                problems[path] = dataclasses.replace(parts.problem, cost=cost)
        per_member = {
            path: _member_costs(members[path], problems[path], normalised, records) for path in members
        }
        for result, paths in zip(results, checkpoint_sets):
            predicted = ensemble_costs(np.stack([per_member[p][0] for p in paths]), spread_weight)
            real = np.mean([per_member[p][2] for p in paths], axis=0)
            shelf = ~problems[paths[0]].scene.object_is_item.numpy()
            predicted_tilt = np.mean([per_member[p][1] for p in paths], axis=0)[:, shelf].max(-1)
            row = score_seed(seed, predicted, real, success)
            row["pick_source"] = records[row["pick"]]["source"]
            result["rows"].append(row)
            result["candidates"][seed] = {
                "predicted_cost_m2": predicted.tolist(),
                "real_cost_m2": [None if math.isinf(v) else v for v in real.tolist()],
                "predicted_worst_shelf_tilt_deg": predicted_tilt.tolist(),
                "real_worst_shelf_tilt_deg": [None if math.isnan(v) else v for v in real_tilt.tolist()],
                "success": success.tolist(),
            }
    for result in results:
        result["summary"] = summarise(result["rows"])
        _print_result(result, cost, spread_weight)
    if json_path:
        report = {
            "provenance": _provenance(outcomes=outcomes_path, outcomes_sha256=_sha256(outcomes_path)),
            "cost": cost,
            "spread_weight": spread_weight,
            "success": document["success"],
            "checkpoint_sets": results,
        }
        _write_json(report, json_path)
        print(f"json: {json_path}", file=sys.stderr)
    if figure:
        tilt_figure(results, document["success"]["max_tilt_deg"], figure)
        print(f"figure: {figure}", file=sys.stderr)


def _auc_text(auc: float | str) -> str:
    return auc if isinstance(auc, str) else f"{auc:.3f}"


def _print_result(result: dict, cost: str, spread_weight: float) -> None:
    print(f"\n{' + '.join(result['checkpoints'])} (cost {cost}, spread weight {spread_weight:g})")
    print("candidate 0, the heuristic, is left out of the successes, the pick, the AUC and the rank")
    print(
        "seed  successes  heuristic  pick  source      pick succeeds  AUC                 rank of first success"
    )
    for row in result["rows"]:
        rank = row["first_success_rank_by_real_cost"]
        print(
            f"{row['seed']:>4}  {row['successes']:>3}/{row['candidates']:<5}  "
            f"{'yes' if row['heuristic_success'] else 'no':<9}  {row['pick']:>4}  {row['pick_source']:<10}  "
            f"{'yes' if row['pick_success'] else 'no':<13}  {_auc_text(row['auc']):<18}  {'-' if rank is None else rank}"
        )
    for summary in result["summary"]:
        seeds, (first, last) = summary["seeds"], summary["group"]
        aucs = ", ".join(f"{seed}: {auc:.3f}" for seed, auc in summary["auc_by_seed"].items()) or "none"
        others = ", ".join(f"{seed} {text}" for seed, text in summary["auc_not_applicable"].items()) or "none"
        print(
            f"seeds {first}-{last} ({len(seeds)} scored): picks that succeed {summary['picks_succeed']}/{len(seeds)}; "
            f"real cost ranks a success first on {summary['real_cost_ranks_success_first']}/"
            f"{summary['seeds_with_success']} seeds with a success; AUC {aucs}; without an AUC: {others}"
        )


def tilt_figure(results: list[dict], max_tilt_deg: float, path: str):
    """Per checkpoint set, one panel (matplotlib, Agg): each candidate's predicted against
    real final tilt of its worst shelf object (deg), coloured by real success, with the
    success threshold on both axes and the line where prediction equals outcome. Returns
    the matplotlib ``Figure``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    values = [max_tilt_deg]
    for result in results:
        for candidates in result["candidates"].values():
            values += [v for v in candidates["real_worst_shelf_tilt_deg"] if v is not None]
            values += [v for v in candidates["predicted_worst_shelf_tilt_deg"] if np.isfinite(v)]
    high = 10.0 * math.ceil(max(values) / 10.0)
    figure = Figure(figsize=(3.8 * len(results), 4.4), layout="constrained")
    FigureCanvasAgg(figure)
    panels = figure.subplots(1, len(results), squeeze=False, sharex=True, sharey=True)[0]
    for axes, result in zip(panels, results):
        points = {True: ([], []), False: ([], [])}
        for candidates in result["candidates"].values():
            for real, predicted, succeeded in zip(
                candidates["real_worst_shelf_tilt_deg"],
                candidates["predicted_worst_shelf_tilt_deg"],
                candidates["success"],
            ):
                if real is None or not np.isfinite(predicted):
                    continue
                points[bool(succeeded)][0].append(min(real, high))
                points[bool(succeeded)][1].append(min(predicted, high))
        axes.plot([0, high], [0, high], color="0.85", linewidth=1, label="predicted = real")
        axes.axvline(max_tilt_deg, color="0.5", linewidth=1, label=f"success threshold {max_tilt_deg:g} deg")
        axes.axhline(max_tilt_deg, color="0.5", linewidth=1)
        for succeeded, colour, label in (
            (False, "tab:red", "real failure"),
            (True, "tab:green", "real success"),
        ):
            axes.scatter(*points[succeeded], s=10, facecolors="none", edgecolors=colour, label=label)
        axes.set_xlim(0, high)
        axes.set_ylim(0, high)
        axes.set_aspect("equal")
        axes.set_title(" + ".join(Path(p).stem for p in result["checkpoints"])[:60], fontsize=9)
        axes.set_xlabel("real worst shelf-object tilt (deg)")
    panels[0].set_ylabel("predicted worst shelf-object tilt (deg)")
    panels[0].legend(loc="upper left", fontsize=7)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    figure.savefig(path, dpi=110)
    return figure


# -- command line -----------------------------------------------------------------------------


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    draw = commands.add_parser("candidates", help="draw the candidate file")
    draw.add_argument("--out", required=True)
    draw.add_argument("--seeds", type=parse_seeds, default=parse_seeds(SEEDS))
    run = commands.add_parser("sim", help="execute the candidates in the simulator")
    run.add_argument("--candidates", required=True, help="the candidate file")
    run.add_argument("--out", required=True, help="the outcome file (resumed where it exists)")
    run.add_argument("--workers", type=_positive, default=2)
    run.add_argument("--seeds", type=parse_seeds, help="default: every seed of the candidate file")
    run.add_argument("--limit", type=_positive, help="only the first N candidates of each seed (a trial)")
    rank = commands.add_parser("score", help="score checkpoint sets on the outcome file")
    rank.add_argument("--outcomes", required=True)
    rank.add_argument(
        "--checkpoints", nargs="+", action="append", required=True, help="one checkpoint set (repeatable)"
    )
    rank.add_argument("--cost", choices=("keyframe", "success"), default="keyframe")
    rank.add_argument("--spread-weight", type=float, default=1.0)
    rank.add_argument("--figure", help="predicted against real worst tilt (PNG)")
    rank.add_argument("--json", help="everything printed, and each candidate's costs and tilts")
    args = parser.parse_args()
    from executive.backends.session import SceneError, UnsupportedCellError

    try:
        if args.command == "candidates":
            draw_candidates(args.seeds, args.out)
        elif args.command == "sim":
            simulate(args.candidates, args.out, args.workers, args.seeds, args.limit)
        else:
            score(args.outcomes, args.checkpoints, args.cost, args.spread_weight, args.figure, args.json)
    except (RankingInputError, UnsupportedCellError, SceneError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        if args.command == "sim":
            print(f"interrupted: the finished seeds are in {args.out}; run again to go on", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
