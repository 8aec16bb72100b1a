"""Training a baseline with stable-baselines3, checkpointed, logged and resumable.

:func:`train` runs one :class:`TrainingRequest`: the method's algorithm
(:mod:`executive.rl.methods`) on its environment, vectorised over ``envs`` processes
(``SubprocVecEnv``; one process: ``DummyVecEnv``), episodes recorded by ``VecMonitor`` and
observations and rewards normalised by ``VecNormalize``. The output folder::

    OUT/policy.zip          the latest policy (stable-baselines3's zip: weights, optimiser, settings)
    OUT/vecnormalize.pkl    the normaliser's running statistics (evaluation needs them)
    OUT/replay_buffer.pkl   SAC only: the replay buffer, for --resume
    OUT/provenance.json     command, commit, environment steps, wall time, CPU time, seeds,
                            settings
    OUT/logs/from_step_N.monitor.csv   one row per finished episode: return r, length l,
                            wall time t and the final-state figures (final_mse_mm2,
                            final_emd_mm, final_cd_mm, success, item_stowed)
    OUT/logs/progress_from_step_N.csv   the algorithm's log (losses, rollout figures)
                            (one file of each per run segment: a resumed run starts new ones
                            at its step N; episodes a stop cut short are in neither)
    OUT/checkpoints/step_N/ policy.zip, vecnormalize.pkl and provenance.json every
                            ``checkpoint_every_steps`` environment steps

Resuming (``resume=True``) loads ``OUT``'s latest policy, normaliser (and replay buffer) and
trains on to the same total of environment steps; its environments start new episodes on
scene seeds ``seed + steps done + rank``. A run stopped by Ctrl-C or SIGTERM saves its latest
state first, so it can be resumed.

Lifecycle: ``train(request)`` blocks until the budget is spent (or a stop), then returns.
"""

from __future__ import annotations

import datetime
import functools
import json
import os
import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from executive.cell.report import write_json_atomically
from executive.rl.dependencies import require
from executive.rl.envs import FINAL_INFO_KEYS
from executive.rl.methods import METHODS, Method
from executive.rl.registration import ID_OF_ENVIRONMENT
from executive.rl.seeds import DRAWN_SCENE_SEEDS, check_training_seed, describe

sb3 = require("stable_baselines3")
sb3_callbacks = require("stable_baselines3.common.callbacks")
sb3_logger = require("stable_baselines3.common.logger")
sb3_vec_env = require("stable_baselines3.common.vec_env")
gymnasium = require("gymnasium")

PROVENANCE_FORMAT = "stowing-rl-policy/1"
POLICY_FILE = "policy.zip"
NORMALISER_FILE = "vecnormalize.pkl"
REPLAY_BUFFER_FILE = "replay_buffer.pkl"
PROVENANCE_FILE = "provenance.json"
MONITOR_FILE = "monitor.csv"
CLIP_NORMALISED = 10.0  # VecNormalize clips normalised observations and rewards to +-this


class TrainingError(Exception):
    """A training that cannot start (one line): e.g. an output folder that holds another run."""


@dataclass(frozen=True)
class TrainingRequest:
    """One training run.

    Attributes:
        method: A name of :data:`executive.rl.methods.METHODS`.
        cell_path: The cell file.
        out: The output folder (see the module docstring).
        steps: The total budget of environment steps (a resumed run trains up to it).
        seed: The training seed (:data:`executive.rl.seeds.TRAINING_SEEDS`).
        envs: Environment processes.
        learning_rate: Overrides the method's default.
        resume: Continue the run in ``out``.
        checkpoint_every_steps: Overrides the method's checkpoint interval.
        rollout_steps: PPO only: overrides ``n_steps`` (per environment).
        progress_bar: Show stable-baselines3's progress bar (tqdm/rich).
        command: The command line, for the provenance.
    """

    method: str
    cell_path: Path
    out: Path
    steps: int
    seed: int
    envs: int = 1
    learning_rate: float | None = None
    resume: bool = False
    checkpoint_every_steps: int | None = None
    rollout_steps: int | None = None
    progress_bar: bool = False
    command: str = ""


@dataclass(frozen=True)
class TrainingSummary:
    """What a run did.

    Attributes:
        env_steps: Environment steps trained in all (every segment).
        wall_time_s: Wall time of training in all (every segment).
        segment_steps: Environment steps of this call.
        segment_wall_time_s: Wall time of this call.
        out: The output folder.
    """

    env_steps: int
    wall_time_s: float
    segment_steps: int
    segment_wall_time_s: float
    out: Path


def _process_cpu_s(pid: int) -> float:
    """User plus system CPU seconds of a live process (Linux ``/proc``); 0 where unreadable."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime, stime


def _cpu_seconds(venv: Any) -> float:
    """CPU seconds used so far by this process and its live environment worker processes."""
    total = time.process_time()
    base = venv.unwrapped if venv is not None else None
    for process in getattr(base, "processes", ()):
        if process.pid is not None:
            total += _process_cpu_s(process.pid)
    return total


def _build_environment(env_id: str, cell_path: str) -> Any:
    """One environment (in a worker process: one torch thread, as data workers use)."""
    import torch

    import executive.rl.registration  # noqa: F401 - registers the ids in this process

    torch.set_num_threads(1)
    return gymnasium.make(env_id, cell=cell_path)


def vectorised_environments(env_id: str, cell_path: Path, envs: int) -> Any:
    """``envs`` environments of ``env_id``: one process each (``SubprocVecEnv``), or in this
    process for one (``DummyVecEnv``)."""
    factories = [functools.partial(_build_environment, env_id, str(cell_path)) for _ in range(envs)]
    if envs == 1:
        return sb3_vec_env.DummyVecEnv(factories)
    return sb3_vec_env.SubprocVecEnv(factories)


def git_commit() -> dict[str, Any]:
    """The repository's commit and whether its work tree differs from it (read-only git)."""
    root = Path(__file__).resolve().parents[2]

    def git(*args: str) -> str | None:
        try:
            done = subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, timeout=30)
        except (OSError, subprocess.SubprocessError):
            return None
        return done.stdout.strip() if done.returncode == 0 else None

    status = git("status", "--porcelain", "--untracked-files=no")
    return {"commit": git("rev-parse", "HEAD") or "unknown", "work_tree_modified": bool(status)}


def _now() -> str:
    return datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")


def read_provenance(folder: Path) -> dict[str, Any]:
    """The provenance of a policy folder.

    Raises:
        TrainingError: There is none, or it cannot be read.
    """
    path = folder / PROVENANCE_FILE
    try:
        provenance = json.loads(path.read_text())
    except FileNotFoundError:
        raise TrainingError(
            f"{folder}: no {PROVENANCE_FILE} (not a folder written by executive rl train)"
        ) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise TrainingError(f"{path}: cannot read it ({error})") from None
    if not isinstance(provenance, dict) or provenance.get("format") != PROVENANCE_FORMAT:
        raise TrainingError(f"{path}: not a {PROVENANCE_FORMAT} provenance file")
    return provenance


class _Run:
    """One call of :func:`train`: the model, its environments and what it saves."""

    def __init__(self, request: TrainingRequest, method: Method, cell_id: str):
        self.request, self.method, self.cell_id = request, method, cell_id
        self.started_at = _now()
        self.observation_size: int | None = None
        self.action_size: int | None = None
        self.env_id = ID_OF_ENVIRONMENT[method.environment]
        self.algorithm = getattr(sb3, method.algorithm)
        self.out = request.out
        self.started = time.perf_counter()
        self.cpu_at_start_s = time.process_time()
        self.previous: dict[str, Any] | None = read_provenance(self.out) if request.resume else None
        self.start_step = int(self.previous["env_steps"]) if self.previous else 0
        self.learning_rate = (
            request.learning_rate
            if request.learning_rate is not None
            else (self.previous["learning_rate"] if self.previous else method.learning_rate)
        )
        self.hyperparameters = self._hyperparameters()
        self.saved_step = self.start_step  # the latest state in ``out`` is of this step
        self.snapshot_step = self.start_step  # ... and the latest checkpoint folder

    def _hyperparameters(self) -> dict[str, Any]:
        if self.previous is not None:
            return dict(self.previous["hyperparameters"])
        settings = dict(self.method.hyperparameters)
        envs = self.request.envs
        if self.method.algorithm == "PPO":
            settings["n_steps"] = self.request.rollout_steps or settings["n_steps"]
            settings["batch_size"] = max(2, min(settings["batch_size"], settings["n_steps"] * envs))
        else:
            # NB: sized to the method's full budget, not this run's, so a quarter-budget sweep
            # run resumed to the full budget is the full run (the buffer never changes size).
            settings["buffer_size"] = max(
                1, min(1_000_000, max(self.request.steps, self.method.default_steps))
            )
            settings["gradient_steps"] = envs  # one gradient step per transition, as with one env
        return settings

    # -- building -------------------------------------------------------------------------

    def environments(self) -> Any:
        logs = self.out / "logs"
        logs.mkdir(parents=True, exist_ok=True)
        venv = vectorised_environments(self.env_id, self.request.cell_path, self.request.envs)
        self.observation_size = int(venv.observation_space.shape[0])
        self.action_size = int(venv.action_space.shape[0])
        venv = sb3_vec_env.VecMonitor(
            venv,
            filename=str(logs / f"from_step_{self.start_step:09d}.{MONITOR_FILE}"),
            info_keywords=FINAL_INFO_KEYS,
        )
        if self.request.resume:
            venv = sb3_vec_env.VecNormalize.load(str(self.out / NORMALISER_FILE), venv)
            venv.training = True
            return venv
        return sb3_vec_env.VecNormalize(
            venv,
            norm_obs=True,
            norm_reward=True,
            clip_obs=CLIP_NORMALISED,
            clip_reward=CLIP_NORMALISED,
            gamma=self.hyperparameters["gamma"],
        )

    def model(self, venv: Any) -> Any:
        if self.request.resume:
            model = self.algorithm.load(
                str(self.out / POLICY_FILE),
                env=venv,
                device="cpu",
                custom_objects={"learning_rate": self.learning_rate},
            )
            if self.method.algorithm == "SAC":
                model.load_replay_buffer(str(self.out / REPLAY_BUFFER_FILE))
            model.set_random_seed(self.request.seed + self.start_step)
        else:
            model = self.algorithm(
                "MlpPolicy",
                venv,
                learning_rate=self.learning_rate,
                seed=self.request.seed,
                device="cpu",
                verbose=0,
                **self.hyperparameters,
            )
        logs = self.out / "logs"
        formats = [sb3_logger.CSVOutputFormat(str(logs / f"progress_from_step_{self.start_step:09d}.csv"))]
        if sb3_logger.SummaryWriter is not None:  # tensorboard installed (not part of the extra)
            formats.append(sb3_logger.TensorBoardOutputFormat(str(logs / "tensorboard")))
        model.set_logger(sb3_logger.Logger(str(logs), formats))
        return model

    # -- saving ---------------------------------------------------------------------------

    def provenance(self, env_steps: int, cpu_time_s: float) -> dict[str, Any]:
        import stable_baselines3
        import torch

        segment = {
            "command": self.request.command,
            "started": self.started_at,
            "from_step": self.start_step,
            "to_step": env_steps,
            "wall_time_s": round(time.perf_counter() - self.started, 1),
            "cpu_time_s": round(cpu_time_s, 1),
            "envs": self.request.envs,
        }
        previous_segments = list(self.previous["segments"]) if self.previous else []
        return {
            "format": PROVENANCE_FORMAT,
            "method": self.method.name,
            "algorithm": self.method.algorithm,
            "env_id": self.env_id,
            "cell": str(self.request.cell_path),
            "cell_id": self.cell_id,
            "command": self.request.command,
            **git_commit(),
            "env_steps": env_steps,
            "step_budget": self.request.steps,
            "wall_time_s": round(
                sum(s["wall_time_s"] for s in previous_segments) + segment["wall_time_s"], 1
            ),
            "cpu_time_s": round(
                sum(s.get("cpu_time_s", 0.0) for s in previous_segments) + segment["cpu_time_s"], 1
            ),
            "seed": self.request.seed,
            "scene_seeds": (
                f"environment rank r starts on scene seed {self.request.seed} + r (+ the steps done, on a "
                f"resume); later episodes draw theirs from {describe(DRAWN_SCENE_SEEDS)}"
            ),
            "envs": self.request.envs,
            "learning_rate": self.learning_rate,
            "hyperparameters": self.hyperparameters,
            "normalisation": {"observations": True, "rewards": True, "clip": CLIP_NORMALISED},
            "observation_size": self.observation_size,
            "action_size": self.action_size,
            "versions": {
                "stable_baselines3": stable_baselines3.__version__,
                "gymnasium": gymnasium.__version__,
                "torch": torch.__version__,
            },
            "segments": [*previous_segments, segment],
            "saved": _now(),
        }

    def save(self, model: Any, venv: Any, *, snapshot: bool) -> None:
        """Writes the latest state into ``out`` (each file replaced whole), and a snapshot folder."""
        steps = int(model.num_timesteps)
        provenance = self.provenance(steps, _cpu_seconds(venv) - self.cpu_at_start_s)
        model.save(str(self.out / f".{POLICY_FILE}.tmp.zip"))
        os.replace(self.out / f".{POLICY_FILE}.tmp.zip", self.out / POLICY_FILE)
        venv.save(str(self.out / f".{NORMALISER_FILE}.tmp"))
        os.replace(self.out / f".{NORMALISER_FILE}.tmp", self.out / NORMALISER_FILE)
        if self.method.algorithm == "SAC":
            model.save_replay_buffer(str(self.out / f".{REPLAY_BUFFER_FILE}.tmp.pkl"))
            os.replace(self.out / f".{REPLAY_BUFFER_FILE}.tmp.pkl", self.out / REPLAY_BUFFER_FILE)
        write_json_atomically(self.out / PROVENANCE_FILE, provenance)
        if snapshot and steps != self.snapshot_step:
            folder = self.out / "checkpoints" / f"step_{steps:09d}"
            folder.mkdir(parents=True, exist_ok=True)
            model.save(str(folder / POLICY_FILE))
            venv.save(str(folder / NORMALISER_FILE))
            write_json_atomically(folder / PROVENANCE_FILE, provenance)
            self.snapshot_step = steps
        self.saved_step = steps


class _Checkpoints(sb3_callbacks.BaseCallback):
    """Saves the run every ``every_steps`` environment steps."""

    def __init__(self, run: _Run, venv: Any, every_steps: int):
        super().__init__()
        self.run, self.venv, self.every_steps = run, venv, every_steps

    def _on_step(self) -> bool:
        if self.num_timesteps - self.run.saved_step >= self.every_steps:
            self.run.save(self.model, self.venv, snapshot=True)
        return True


def train(request: TrainingRequest, progress: Callable[[str], None] = print) -> TrainingSummary:
    """Runs ``request`` (see the module docstring).

    Raises:
        TrainingError: A bad request (unknown method, seed outside the training range, an
            output folder that holds a run when not resuming, or none or another method's
            or cell's when resuming).
        executive.config.loading.ConfigError, executive.cell.open.UnsupportedCellError: The
            cell cannot be used.
    """
    from executive.rl.envs import loaded

    method = METHODS.get(request.method)
    if method is None:
        raise TrainingError(f"unknown method {request.method!r} (methods: {', '.join(METHODS)})")
    try:
        check_training_seed(request.seed)
    except ValueError as error:
        raise TrainingError(str(error)) from None
    cell = loaded(request.cell_path)
    _check_out(request, method, cell.config.cell_id)
    request.out.mkdir(parents=True, exist_ok=True)
    run = _Run(request, method, cell.config.cell_id)
    remaining = request.steps - run.start_step
    if remaining <= 0:
        progress(f"{request.out}: already trained {run.start_step} of {request.steps} environment steps")
        return TrainingSummary(run.start_step, float(run.previous["wall_time_s"]), 0, 0.0, request.out)
    import torch

    # NB: one thread: on 2 cores shared with the environment processes, torch's default of
    # one thread per core made SAC's gradient steps 4x and PPO's updates 15x slower.
    torch.set_num_threads(1)
    venv = run.environments()
    stopped = False
    try:
        model = run.model(venv)
        progress(
            f"rl train: {method.name} ({method.algorithm} on {run.env_id}) on {cell.config.cell_id}, "
            f"seed {request.seed}, {request.envs} environment process(es), learning rate {run.learning_rate:g}: "
            f"environment steps {run.start_step} -> {request.steps}"
        )
        every = request.checkpoint_every_steps or method.checkpoint_every_steps
        try:
            model.learn(
                total_timesteps=remaining,
                callback=_Checkpoints(run, venv, every),
                reset_num_timesteps=not request.resume,
                progress_bar=request.progress_bar,
            )
        except BaseException:
            stopped = True
            if model.num_timesteps > run.saved_step:
                run.save(model, venv, snapshot=False)  # a stopped run can be resumed from here
            raise
        run.save(model, venv, snapshot=True)
    finally:
        _close(venv, stopped=stopped)
    provenance = read_provenance(request.out)
    segment = provenance["segments"][-1]
    return TrainingSummary(
        env_steps=int(provenance["env_steps"]),
        wall_time_s=float(provenance["wall_time_s"]),
        segment_steps=int(provenance["env_steps"]) - run.start_step,
        segment_wall_time_s=float(segment["wall_time_s"]),
        out=request.out,
    )


def _close(venv: Any, *, stopped: bool) -> None:
    """Closes the environments; after a stop, ends their worker processes instead.

    NB: a stop (Ctrl-C, SIGTERM) can land between two workers' answers to a step, and
    ``SubprocVecEnv.close`` then waits for an answer already read: it would hang forever.
    """
    base = venv.unwrapped
    if stopped and isinstance(base, sb3_vec_env.SubprocVecEnv):
        for process in base.processes:
            process.terminate()
        for process in base.processes:
            process.join(timeout=10)
        base.closed = True
        return
    try:
        venv.close()
    except (EOFError, BrokenPipeError, ConnectionResetError):
        pass  # worker processes a Ctrl-C already ended


def _check_out(request: TrainingRequest, method: Method, cell_id: str) -> None:
    """Refuses an output folder that does not fit ``request`` (see :func:`train`)."""
    has_policy = (request.out / POLICY_FILE).exists()
    if not request.resume:
        if has_policy:
            raise TrainingError(
                f"--out {request.out} already holds a policy: give --resume to continue it, or another --out"
            )
        return
    if not has_policy:
        raise TrainingError(f"--resume: {request.out} holds no {POLICY_FILE} to continue")
    provenance = read_provenance(request.out)
    for key, wanted in (("method", method.name), ("cell_id", cell_id), ("seed", request.seed)):
        if provenance.get(key) != wanted:
            raise TrainingError(
                f"--resume: {request.out} was trained with {key} {provenance.get(key)!r}, not {wanted!r}"
            )
    if method.algorithm == "SAC" and not (request.out / REPLAY_BUFFER_FILE).exists():
        raise TrainingError(
            f"--resume: {request.out} holds no {REPLAY_BUFFER_FILE} (SAC resumes with its buffer)"
        )
