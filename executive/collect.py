"""``executive collect``: dynamics data from random cells and random skill parameters.

Every episode ``i`` of a run with seed ``s`` draws, from ``numpy.random.default_rng([s, i])``
only (so any machine gets the same draws): a shelf width and object count within the
collection cell's ``collection`` ranges, the cell seed (sizes, densities, tilts), and the
skill's parameters uniformly within the cell's bounds. With ``near_heuristic_fraction`` f > 0,
each episode also draws whether it is one of the fraction f whose parameters are instead
the heuristic's for the episode's scene (:mod:`skills.heuristics`) plus Gaussian offsets,
clipped into the bounds: uniform draws over the whole box rarely stand the objects up
(sweep: 13 of 256 recorded episodes), so a model trained on them has never seen the outcome
a planner wants. The offsets' spread (:data:`NEAR_HEURISTIC_SPREADS`): ``band`` (the
default), a standard deviation of 5 mm for lengths and 1.25 deg for angles (95 % of the
draws within +-1 cm and +-2.5 deg: the band in which sweeps work); ``wide``, 15 % of each bound's width (datasets without the
attribute). These draws come after the uniform ones, so f = 0 reproduces older datasets
exactly. Sweep and push start from the settled
scene; a skill with ``collection_prerequisites`` (transport: push) first runs them with
heuristic parameters, unrecorded, and is skipped if one of them fails its verification (the
push leaves no graspable overhang). The skill then runs in the simulator and the scene is recorded at the
start and at every key pose reached (see :mod:`models.dynamics.dataset` for the format).

Episodes that cannot be recorded (no scene fits, objects interpenetrate, an object leaves
the workspace, a simulator error) are written as ``skipped`` with their reason. Workers run
episodes in separate processes; the parent writes each finished episode and flags it
complete, so an interrupted run resumes where it stopped.
"""

from __future__ import annotations

import os
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from executive.config.loading import ConfigError, LoadedCell, catalog_problems, load_cell, parse_data
from executive.config.schema import CellConfig
from skills.parameter_spaces import ParameterSpace

WORKSPACE_MARGIN_M = 0.10  # an object this far below the table top has left the workspace
RECORDED_GRIPPER_PARTICLES = 32  # the simulator's recorded finger points (8 in each of 4 finger boxes)
_MAX_DRAWS = 100
NEAR_HEURISTIC_SPREADS = ("band", "wide")
BAND_STD_M, BAND_STD_DEG = 0.005, 1.25  # ``band``: std of the offsets, by the parameter's unit
WIDE_STD_FRACTION = 0.15  # ``wide``: std of the offsets, as a fraction of each bound's width


class CollectionError(Exception):
    """The collection cannot start (bad cell, bad arguments); one line."""


@dataclass(frozen=True)
class EpisodePlan:
    """The draws of one episode.

    Attributes:
        index: Episode index.
        shelf_width_m: Drawn shelf width.
        object_count: Drawn number of shelf objects.
        cell_seed: Seed of the cell's scene sampling.
        parameters: Physical skill parameters by name (uniform within the bounds).
        heuristic_offsets: For an episode drawn near the heuristic, the physical offset of
            each parameter from the heuristic's value (the worker adds it to the heuristic
            of the scene it meets); None for a uniform episode.
    """

    index: int
    shelf_width_m: float
    object_count: int
    cell_seed: int
    parameters: dict[str, float]
    heuristic_offsets: dict[str, float] | None = None


def near_heuristic_std(name: str, low: float, high: float, spread: str) -> float:
    """The standard deviation of a near-heuristic offset of parameter ``name`` (bounds
    ``low``-``high``, physical units) with ``spread`` (:data:`NEAR_HEURISTIC_SPREADS`)."""
    if spread == "wide":
        return WIDE_STD_FRACTION * (high - low)
    if name.endswith("_deg"):
        return BAND_STD_DEG
    if name.endswith("_m"):
        return BAND_STD_M
    raise CollectionError(f"parameter {name!r}: the band spread needs a unit suffix _m or _deg")


def plan_episode(
    cell: LoadedCell,
    skill: str,
    seed: int,
    index: int,
    near_heuristic_fraction: float = 0.0,
    near_heuristic_spread: str = "band",
) -> EpisodePlan:
    """The deterministic draws of episode ``index`` (NumPy only, no simulator)."""
    config = cell.config
    assert config.collection is not None
    rng = np.random.default_rng([seed, index])
    width_range, count_range = config.collection.shelf_width_m, config.collection.shelf_object_count
    for _ in range(_MAX_DRAWS):
        width = round(float(rng.uniform(width_range.min, width_range.max)), 4)
        count = int(rng.integers(count_range.min, count_range.max + 1))
        if not catalog_problems(concrete_config(config, width, count), cell.catalog):
            break
    else:
        raise CollectionError(
            f"episode {index}: no width/count in the collection ranges passes the free-slot rule"
        )
    cell_seed = int(rng.integers(0, 2**31 - 1))
    step = next(s for s in config.skills if s.skill == skill)
    space = ParameterSpace.from_bounds(skill, step.bounds)
    parameters = {name: float(rng.uniform(low, high)) for name, low, high in space.bounds}
    offsets = None
    if near_heuristic_fraction > 0:
        near = float(rng.uniform()) < near_heuristic_fraction
        normal = rng.standard_normal(len(space.bounds))
        if near:
            offsets = {
                name: float(z * near_heuristic_std(name, low, high, near_heuristic_spread))
                for z, (name, low, high) in zip(normal, space.bounds)
            }
    return EpisodePlan(
        index=index,
        shelf_width_m=width,
        object_count=count,
        cell_seed=cell_seed,
        parameters=parameters,
        heuristic_offsets=offsets,
    )


def concrete_config(config: CellConfig, width_m: float, count: int) -> CellConfig:
    """The collection cell with one drawn width and object count."""
    data = config.model_dump(mode="json")
    data["shelf"]["width_m"] = width_m
    data["shelf_objects"]["objects"] = data["shelf_objects"]["objects"][:count]
    data["collection"] = None
    return parse_data(CellConfig, data)


# -- worker side -------------------------------------------------------------------------

_WORKER: dict = {}


def _die_with_parent(parent_pid: int) -> None:
    """Ends this worker when the collecting process dies (Linux: ``PR_SET_PDEATHSIG``).

    Else a worker whose parent was killed finishes its episode, then prints the broken
    pipe's traceback as it hands the episode to nobody. Elsewhere a no-op.
    """
    import ctypes
    import signal

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # 1: PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() != parent_pid:  # the parent died before the request took effect
        os._exit(0)


def _worker_init(
    cell_path: str, skill: str, seed: int, particles_per_object: int, parent_pid: int | None = None
) -> None:
    import torch

    if (
        parent_pid is not None and os.getpid() != parent_pid
    ):  # a pool worker (one worker runs in the collecting process)
        _die_with_parent(parent_pid)
    torch.set_num_threads(1)
    _WORKER.update(cell=load_cell(cell_path), skill=skill, seed=seed, particles=particles_per_object, sims={})


def _session_for(plan: EpisodePlan):
    """This worker's opened cell for the plan's width and object count, reset to its seed."""
    from executive.cell.open import open_cell

    key = (plan.shelf_width_m, plan.object_count)
    sessions = _WORKER["sims"]
    base: LoadedCell = _WORKER["cell"]
    if key not in sessions:
        for old in sessions.values():
            old.close()
        sessions.clear()
        concrete = LoadedCell(config=concrete_config(base.config, *key), catalog=base.catalog, path=base.path)
        sessions[key] = open_cell(concrete, plan.cell_seed)
        return sessions[key]
    sessions[key].reset(plan.cell_seed)
    return sessions[key]


def _frame(sim, particles_per_object: int) -> dict:
    state = sim.state()
    particle_set = sim.particles(particles_per_object, include_fixtures=False)
    return {
        "object_particles": particle_set.positions_in_world_m.reshape(
            len(state.objects), particles_per_object, 3
        ),
        "object_poses": np.array(
            [[*o.position_in_world_m, *o.quaternion_wxyz_in_world] for o in state.objects]
        ),
        "gripper_particles": sim.gripper_particles_in_world_m(),
        "gripper_poses": np.array(
            [*state.gripper.position_in_world_m, *state.gripper.quaternion_wxyz_in_world]
        ),
        "fingerpad_distance_m": state.gripper.fingerpad_distance_m,
        "time_s": float(state.time_s),
    }


def _run_episode(plan: EpisodePlan, before_skill: Callable[[object], None] | None = None) -> dict:
    """Runs and records one episode in this worker's simulator.

    ``before_skill``: called with the session's simulator (``CellSession.simulator``) right
    before the recorded skill starts (after its prerequisites, e.g. transport's push); the noise-floor
    benchmark (``benchmarks/dynamics_noise_floor.py``) changes the objects' masses there.
    """
    from executive.backends.session import SceneError, SimulationError
    from executive.cell.skills import CellSkills
    from skills.execution import ExecutionState
    from skills.registry import primitive

    skill, particles = _WORKER["skill"], _WORKER["particles"]
    record = {
        "index": plan.index,
        "status": "skipped",
        "reason": "",
        "cell_seed": plan.cell_seed,
        "shelf_width_m": plan.shelf_width_m,
        "parameter_names": list(plan.parameters),
        "parameters": list(plan.parameters.values()),
        "parameter_source": "uniform" if plan.heuristic_offsets is None else "near_heuristic",
    }
    try:
        session = _session_for(plan)
        sim, robot = session.simulator, session.robot  # collection records the simulator's truth
        skills = CellSkills(session.cell, robot, session.ground_truth)
        for name in primitive(skill).collection_prerequisites:
            first = skills.execute(name, skills.heuristic(name), settle=False)  # as the data always was
            passed, verdict = primitive(name).verify(first.checks, skills.limits)
            if first.state is not ExecutionState.SUCCEEDED or not passed:
                record["reason"] = f"the {name} before {skill} did not pass ({first.state.value}; {verdict})"
                return record
        parameters = plan.parameters
        if plan.heuristic_offsets is not None:
            heuristic = skills.heuristic(skill)
            parameters = {
                name: min(max(heuristic[name] + plan.heuristic_offsets[name], low), high)
                for name, low, high in skills.space(skill).bounds
            }
            record["parameters"] = list(parameters.values())
        if before_skill is not None:
            before_skill(sim)
        frames, labels = [_frame(sim, particles)], ["start"]

        def on_reached(label: str) -> None:
            frames.append(_frame(sim, particles))
            labels.append(label)

        robot.on_key_pose_reached = on_reached
        execution = skills.execution(skill, parameters, settle=False)  # the data ends at the last key pose
        start_s = frames[0]["time_s"]
        execution.run_to_end()
        table_top = sim.cell.config.table.top_height_m
        lowest = min(o.position_in_world_m[2] for o in sim.state().objects)
        if lowest < table_top - WORKSPACE_MARGIN_M:
            record["reason"] = f"an object left the workspace (fell to z = {lowest:.2f} m)"
            return record
        if len(frames) < 2:
            record["reason"] = f"no key pose reached ({execution.record.reason})"
            return record
    except (SceneError, SimulationError) as error:
        record["reason"] = str(error)
        return record
    except Exception as error:  # noqa: BLE001 - a simulator error skips this episode only
        record["reason"] = f"simulator error: {type(error).__name__}: {error}"
        record["traceback"] = traceback.format_exc(limit=3)
        return record

    targets = [
        pose.position_in_world_m + pose.quaternion_wxyz_in_world for pose in execution.record.key_poses
    ]
    gripper_poses = np.array([f["gripper_poses"] for f in frames])
    planned = np.array([targets[k] if k < len(targets) else gripper_poses[k] for k in range(len(frames))])
    specs = sim.scene_sample.objects
    record.update(
        status="ok",
        labels=labels,
        execution_state=execution.state.value,
        object_particles=np.array([f["object_particles"] for f in frames]),
        object_poses=np.array([f["object_poses"] for f in frames]),
        object_local_particles=np.array([sim.local_particles(o.spec.name, particles) for o in specs]),
        object_sizes=np.array([o.spec.size_m for o in specs]),
        object_is_item=np.array([o.spec.role == "item" for o in specs]),
        object_mass_kg=np.array([o.spec.mass_kg() for o in specs]),
        object_catalog_keys=[o.spec.kind for o in specs],
        fixture_boxes=np.array(
            [[*f.position_in_world_m, *f.quaternion_wxyz_in_world, *f.size_m] for f in sim.state().fixtures]
        ),
        fixture_particles=sim.particles(particles, include_fixtures=True)
        .positions_in_world_m[len(specs) * particles :]
        .reshape(-1, particles, 3),
        gripper_particles=np.array([f["gripper_particles"] for f in frames]),
        gripper_poses=gripper_poses,
        fingerpad_distance_m=np.array([f["fingerpad_distance_m"] for f in frames]),
        planned_gripper_poses=planned,
        time_s=np.array([f["time_s"] - start_s for f in frames]),
    )
    return record


# -- parent side -------------------------------------------------------------------------


def collect(
    cell_path: str | Path,
    *,
    skill: str,
    episodes: int,
    workers: int,
    seed: int,
    out: str | Path,
    particles_per_object: int = 64,
    near_heuristic_fraction: float = 0.0,
    near_heuristic_spread: str = "band",
    progress: bool = True,
) -> dict:
    """Collects ``episodes`` episodes of ``skill`` into ``out`` (resuming a previous run).

    ``near_heuristic_fraction``, ``near_heuristic_spread``: the share of episodes drawn near
    the heuristic, and how far from it (module docstring).

    Returns:
        Counts: ``recorded``, ``skipped``, ``already_done``, and the reasons of skips.

    Raises:
        CollectionError: The cell is not a collection cell, or the arguments are unusable.
    """
    from tqdm import tqdm

    from models.dynamics.dataset import DatasetError, completed_indices, open_for_writing, write_episode
    from skills.registry import primitive, skill_names

    try:
        cell = load_cell(cell_path)
    except ConfigError as error:
        raise CollectionError(str(error).splitlines()[0]) from None
    if cell.config.collection is None:
        raise CollectionError(f"{cell_path}: not a collection cell (it has no 'collection' section)")
    if cell.config.backend.kind != "sim":
        raise CollectionError(
            f"{cell_path}: backend.kind: collection records the simulator's physics; it needs 'sim' "
            f"(got {cell.config.backend.kind!r})"
        )
    steps = {s.skill for s in cell.config.skills}
    before = primitive(skill).collection_prerequisites if skill in skill_names() else ()
    if any(name not in steps for name in (skill, *before)):
        raise CollectionError(
            f"{cell_path}: skill {skill!r}"
            + (f" and what runs before it ({', '.join(before)})" if before else "")
            + " must be steps of the cell"
        )
    if episodes < 1 or workers < 1 or particles_per_object < 1:
        raise CollectionError("--episodes, --workers and --particles-per-object must be at least 1")
    if not 0.0 <= near_heuristic_fraction <= 1.0:
        raise CollectionError(f"--near-heuristic must lie within 0-1 (got {near_heuristic_fraction})")
    if near_heuristic_spread not in NEAR_HEURISTIC_SPREADS:
        raise CollectionError(
            f"--near-spread must be one of {', '.join(NEAR_HEURISTIC_SPREADS)} (got {near_heuristic_spread!r})"
        )
    try:
        handle = open_for_writing(
            Path(out),
            skill=skill,
            seed=seed,
            cell=cell.config.cell_id,
            particles_per_object=particles_per_object,
            gripper_particles=RECORDED_GRIPPER_PARTICLES,
            near_heuristic_fraction=near_heuristic_fraction,
            near_heuristic_spread=near_heuristic_spread,
        )
    except DatasetError as error:
        raise CollectionError(str(error)) from None
    done = completed_indices(handle)
    todo = [
        plan_episode(cell, skill, seed, index, near_heuristic_fraction, near_heuristic_spread)
        for index in range(episodes)
        if index not in done
    ]
    counts = {"recorded": 0, "skipped": 0, "already_done": len(done & set(range(episodes))), "reasons": {}}
    bar = tqdm(
        total=episodes,
        initial=counts["already_done"],
        desc=f"collect {skill}",
        unit="episode",
        disable=not progress,
    )
    context = get_context("fork")
    initargs = (str(cell_path), skill, seed, particles_per_object, os.getpid())
    try:
        if workers == 1:
            _worker_init(*initargs)
            results = map(_run_episode, todo)
            pool = None
        else:
            pool = context.Pool(workers, initializer=_worker_init, initargs=initargs)
            results = pool.imap_unordered(_run_episode, todo)
        for record in results:
            write_episode(handle, record)
            if record["status"] == "ok":
                counts["recorded"] += 1
            else:
                counts["skipped"] += 1
                key = record["reason"].split(" (")[0]
                counts["reasons"][key] = counts["reasons"].get(key, 0) + 1
            bar.update(1)
            bar.set_postfix(recorded=counts["recorded"], skipped=counts["skipped"])
        if pool is not None:
            pool.close()
            pool.join()
    finally:
        bar.close()
        handle.close()
        if workers == 1:
            for sim in _WORKER.get("sims", {}).values():
                sim.close()
    return counts
