"""Training a dynamics model on a collected dataset, with early stopping on validation.

Lifecycle: :func:`train` loads the train and validation splits, computes the normalisation
from the training transitions, fits with Adam (learning rate reduced on plateau) for a
number of optimiser steps (the budget: the same for every model of a comparison, whatever
the machine's speed; optionally also a patience on validation or a wall-time cap), keeps the
weights of the best validation epoch, and writes a checkpoint holding the config, the
normalisation, those weights and the run's figures. After every epoch the whole training
state (weights, optimiser, scheduler, random generators, counters) is written atomically
to a resume file beside the checkpoint; ``resume=True`` continues from it, to the same
weights an uninterrupted run reaches, and a finished run deletes it.

Two training modes, the same for every model: ``rollout`` (the default) feeds each episode's
own predictions forward through all of its key poses, as evaluation and planning do, and
averages the loss over every predicted frame (gradients flow through the whole rollout);
``one_step`` predicts every transition from the recorded scene. NB: one-step models were
good for one transition and poor for the 5-14 of a skill, because their errors compound
on inputs they never saw in training; validation, and so early stopping, uses the mode's
own loss.
"""

from __future__ import annotations

import json
import os
import re
import time
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from models.dynamics.dataset import load_dataset
from models.dynamics.gripper_layout import layouts_from_episodes
from models.dynamics.particle_gnn import PAPER_RADII_M, GNNConfig, Normalisation, ParticleGNN
from models.dynamics.particles import layout_count
from models.dynamics.precision import planning_dtype
from models.dynamics.test_errors import RecordedErrorsError, test_error_of
from models.dynamics.transitions import TransitionBatch, collate, episode_transitions, gripper_subset

MAX_OBJECTS = 5  # 4 shelf objects and the item
MAX_FIXTURES = 5  # table top, shelf board, two side walls, back wall


class TrainingError(Exception):
    """Training cannot run (no data, bad arguments); one line."""


def episodes_to_batch(
    episodes: list,
    particles_per_object: int | None = None,
    source: str = "data",
    gripper_particles: int | None = None,
    layout: str = "uniform",
) -> tuple[TransitionBatch, list[list[int]]]:
    """The transitions of ``episodes`` as one padded batch, with ``layout``'s particles.

    Returns:
        The batch, and per episode the indices of its transitions in frame order.
    """
    transitions, index = [], []
    for episode in episodes:
        these = episode_transitions(episode, particles_per_object, gripper_particles, layout)
        index.append(list(range(len(transitions), len(transitions) + len(these))))
        transitions.extend(these)
    if not transitions:
        raise TrainingError(f"{source}: no transitions")
    return collate(transitions, MAX_OBJECTS, MAX_FIXTURES), [these for these in index if these]


def load_episode_transitions(
    data: str | Path,
    split: str | None,
    particles_per_object: int | None = None,
    max_episodes: int | None = None,
    gripper_particles: int | None = None,
    layout: str = "uniform",
) -> tuple[TransitionBatch, list[list[int]]]:
    """All transitions of one split (all episodes when None); see :func:`episodes_to_batch`.

    ``max_episodes`` keeps the first episodes only (the training-set-size study).
    """
    _, episodes, _ = load_dataset(data, split)
    episodes = episodes[:max_episodes] if max_episodes else episodes
    return episodes_to_batch(episodes, particles_per_object, f"{data} ({split})", gripper_particles, layout)


def load_transitions(
    data: str | Path,
    split: str | None,
    particles_per_object: int | None = None,
    max_episodes: int | None = None,
) -> TransitionBatch:
    """All transitions of one split as a single padded batch (see :func:`load_episode_transitions`)."""
    return load_episode_transitions(data, split, particles_per_object, max_episodes)[0]


def rollout_loss(
    model: torch.nn.Module, batch: TransitionBatch, episodes: list[list[int]]
) -> tuple[torch.Tensor, dict[str, float]]:
    """Mean loss over every frame of ``episodes`` rolled out on the model's own predictions.

    Args:
        model: A dynamics model with ``loss_from``.
        batch: Transitions (the targets and the gripper motion of every frame).
        episodes: Per episode, its transition indices in ``batch`` in frame order.
    """
    total, frames, current, active = 0.0, 0, None, []
    for frame in range(max(len(these) for these in episodes)):
        now_active = [number for number, these in enumerate(episodes) if len(these) > frame]
        step = batch.select(torch.tensor([episodes[number][frame] for number in now_active]))
        if current is not None:
            position = {number: row for row, number in enumerate(active)}
            current = current[torch.tensor([position[number] for number in now_active])]
            centres = current.mean(dim=2, keepdim=True)
            step = replace(
                step,
                object_particles=current,
                object_offsets=(current - centres) * step.object_valid[:, :, None, None],
            )
        objects, gripper = model(step)
        loss, _ = model.loss_from(step, objects, gripper)
        total = total + loss * len(now_active)
        frames += len(now_active)
        current, active = objects, now_active
    loss = total / frames
    return loss, {"objects": float(loss.detach())}


MODEL_KINDS = ("ours", "robocraft", "object")


def model_from_config(config: GNNConfig, normalisation: Normalisation) -> torch.nn.Module:
    """The model class a config describes."""
    from models.dynamics.object_gnn import ObjectGNN

    return (
        ObjectGNN(config, normalisation) if config.variant == "object" else ParticleGNN(config, normalisation)
    )


def build_model(kind: str, skill: str, normalisation: Normalisation, **overrides) -> torch.nn.Module:
    """A fresh model of ``kind`` (``ours``, ``robocraft``, ``object``) for ``skill``."""
    object_radius, gripper_radius = PAPER_RADII_M[skill]
    if kind not in MODEL_KINDS:
        raise TrainingError(f"unknown model {kind!r} (expected one of {', '.join(MODEL_KINDS)})")
    settings = {
        "variant": kind,
        "object_radius_m": object_radius,
        "gripper_radius_m": gripper_radius,
        "aux_weight": 0.1 if kind == "ours" else 0.0,  # RoboCraft and object-level: no auxiliary loss
        "object_pooling": kind != "object",  # the same for both particle models
    }
    config = GNNConfig(**{**settings, **overrides})
    return model_from_config(config, normalisation)


def evaluate_loss(
    model: torch.nn.Module, batch: TransitionBatch, episodes: list[list[int]], mode: str, batch_size: int
) -> float:
    """Mean loss over ``batch`` without gradients (``batch_size`` transitions or episodes at once)."""
    model.eval()
    losses, weights = [], []
    with torch.no_grad():
        if mode == "rollout":
            for start in range(0, len(episodes), batch_size):
                part = episodes[start : start + batch_size]
                losses.append(float(rollout_loss(model, batch, part)[0]))
                weights.append(sum(len(these) for these in part))
        else:
            for start in range(0, len(batch), batch_size):
                part = batch.select(slice(start, start + batch_size))
                losses.append(float(model.loss(part)[0]))
                weights.append(len(part))
    model.train()
    return sum(loss * weight for loss, weight in zip(losses, weights)) / sum(weights)


TRAINING_MODES = ("rollout", "one_step")


def shuffled_masses(episodes: list, seed: int) -> list:
    """``episodes`` with every object's mass exchanged at random with another object's of the
    same role (the shuffled-mass control: the masses keep their distribution and lose their
    link to the dynamics)."""
    rng = np.random.default_rng([seed, 31])
    pools = {}
    for number, episode in enumerate(episodes):
        for slot, is_item in enumerate(episode.object_is_item):
            pools.setdefault(bool(is_item), []).append((number, slot))
    masses = [episode.object_mass_kg.copy() for episode in episodes]
    for places in pools.values():
        values = [episodes[number].object_mass_kg[slot] for number, slot in places]
        for (number, slot), value in zip(places, rng.permutation(values)):
            masses[number][slot] = value
    return [replace(episode, object_mass_kg=mass) for episode, mass in zip(episodes, masses)]


def resume_path(out: str | Path) -> Path:
    """The resume file of a training whose checkpoint goes to ``out``."""
    out = Path(out)
    return out.with_name(out.stem + ".resume.pt")


def _write_atomically(payload: dict, path: Path) -> None:
    """Writes ``payload`` to ``path`` through a temporary beside it, removed if the write is
    interrupted (a SIGTERM's exception mid-write leaves ``path`` as it was and nothing else)."""
    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        torch.save(payload, temporary)
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


def train(
    data: str | Path | list[str | Path],
    *,
    skill: str,
    kind: str,
    out: str | Path,
    epochs: int = 10_000,
    batch_size: int = 8,
    learning_rate: float = 1e-3,
    seed: int = 0,
    steps: int = 3000,
    time_budget_s: float | None = None,
    patience: int | None = None,
    max_episodes: int | None = None,
    mode: str = "rollout",
    episodes_per_batch: int = 4,
    shuffle_mass: bool = False,
    resume: bool = False,
    resume_file: str | Path | None = None,
    progress: bool = True,
    **overrides,
) -> dict:
    """Trains one model for ``steps`` optimiser steps and writes its checkpoint to ``out``.

    Args:
        data: A dataset folder, or several whose splits are joined (each folder's own split
            by episode index, see :mod:`models.dynamics.dataset`).
        steps: Optimiser steps (the budget); ``epochs``, ``patience`` (epochs without a
            better validation loss) and ``time_budget_s`` (wall time) can stop it earlier.
        shuffle_mass: Train on masses shuffled between objects (the control of a mass model).
        resume: Continue from ``resume_file`` (refused if it was written for other settings).
        resume_file: Where the training state goes after every epoch (default beside
            ``out``, :func:`resume_path`); deleted when the training finishes.
        overrides: :class:`GNNConfig` fields (``particle_layout``, ``mass_feature``, ...).

    Returns:
        The run's figures (also stored in the checkpoint): epochs, steps, best validation
        loss, training time, transitions used.

    Raises:
        TrainingError: Bad arguments, no data, or a resume file that does not match.
    """
    from tqdm import tqdm

    if mode not in TRAINING_MODES:
        raise TrainingError(f"unknown training mode {mode!r} (expected one of {', '.join(TRAINING_MODES)})")
    layout = overrides.get("particle_layout", "uniform")
    try:
        layout_count(layout)
    except ValueError as error:
        raise TrainingError(str(error)) from None
    if shuffle_mass and not overrides.get("mass_feature"):
        raise TrainingError("shuffle_mass is the control of a model with a mass feature (mass_feature=True)")
    resume_file = Path(resume_file) if resume_file is not None else resume_path(out)
    folders = [data] if isinstance(data, (str, Path)) else list(data)
    data = ",".join(str(folder) for folder in folders)  # the name of the joined data
    settings = {
        "data": data, "skill": skill, "kind": kind, "seed": seed, "mode": mode,
        "learning_rate": learning_rate, "batch_size": batch_size, "episodes_per_batch": episodes_per_batch,
        "max_episodes": max_episodes, "shuffle_mass": shuffle_mass, "overrides": dict(sorted(overrides.items())),
    }  # fmt: skip
    torch.manual_seed(seed)
    generator = np.random.default_rng(seed)
    particles, gripper = overrides.get("particles_per_object"), overrides.get("gripper_particles")
    recorded = [episode for folder in folders for episode in load_dataset(folder, "train", skill=skill)[1]]
    recorded = recorded[:max_episodes] if max_episodes else recorded
    try:
        recorded = [gripper_subset(episode, gripper) for episode in recorded]
    except ValueError as error:
        raise TrainingError(str(error)) from None
    validation_recorded = [
        episode for folder in folders for episode in load_dataset(folder, "validation", skill=skill)[1]
    ]
    if shuffle_mass:
        recorded = shuffled_masses(recorded, seed)
        validation_recorded = shuffled_masses(validation_recorded, seed + 1)
    train_batch, train_episodes = episodes_to_batch(recorded, particles, f"{data} (train)", layout=layout)
    layouts = layouts_from_episodes(recorded)
    try:
        validation_batch, validation_episodes = episodes_to_batch(
            [gripper_subset(episode, gripper) for episode in validation_recorded],
            particles,
            f"{data} (validation)",
            layout=layout,
        )
    except TrainingError:
        # Tiny datasets (tests): validate on the training data.
        validation_batch, validation_episodes = train_batch, train_episodes
    normalisation = Normalisation.from_batch(train_batch)
    model = build_model(kind, skill, normalisation, **overrides)
    # NB: the object model has no auxiliary head; its config keeps aux_weight 0.
    optimiser = torch.optim.Adam(model.parameters(), lr=learning_rate)
    scheduler = torch.optim.lr_scheduler.ReduceLROnPlateau(optimiser, factor=0.5, patience=5)
    best, best_state, stale, steps_done, epochs_run, elapsed_before = float("inf"), None, 0, 0, 0, 0.0
    if resume:
        state = _read_checkpoint(resume_file) if resume_file.is_file() else None
        if state is None:
            raise TrainingError(f"{resume_file}: no resume file to continue from (train without --resume)")
        if not isinstance(state, dict) or state.get("settings") != settings:
            raise TrainingError(
                f"{resume_file}: was written by a training with other settings; resume it with those"
            )
        model.load_state_dict(state["model"])
        optimiser.load_state_dict(state["optimiser"])
        scheduler.load_state_dict(state["scheduler"])
        generator.bit_generator.state = state["numpy_rng"]
        torch.set_rng_state(state["torch_rng"])
        best, best_state, stale = state["best"], state["best_state"], state["stale"]
        steps_done, epochs_run, elapsed_before = state["steps"], state["epochs"], state["elapsed_s"]
    started = time.perf_counter()
    bar = tqdm(
        total=steps, initial=steps_done, desc=f"train {kind} {skill}", unit="step", disable=not progress
    )
    loss = torch.tensor(float("nan"))
    try:
        while steps_done < steps and epochs_run < epochs:
            epochs_run += 1
            if mode == "rollout":
                order = generator.permutation(len(train_episodes))
                groups = [
                    [train_episodes[number] for number in order[start : start + episodes_per_batch]]
                    for start in range(0, len(order), episodes_per_batch)
                ]
            else:
                order = generator.permutation(len(train_batch))
                groups = [order[start : start + batch_size] for start in range(0, len(order), batch_size)]
            for group in groups:
                if mode == "rollout":
                    loss, _ = rollout_loss(model, train_batch, group)
                else:
                    loss, _ = model.loss(train_batch.select(torch.from_numpy(group)))
                optimiser.zero_grad()
                loss.backward()
                torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
                optimiser.step()
                steps_done += 1
                bar.update(1)
                if steps_done >= steps:
                    break
            validation = evaluate_loss(model, validation_batch, validation_episodes, mode, 32)
            scheduler.step(validation)
            if validation < best - 1e-6:
                best, stale = validation, 0
                best_state = {name: value.detach().clone() for name, value in model.state_dict().items()}
            else:
                stale += 1
            bar.set_postfix(
                train=f"{float(loss.detach()):.4f}", validation=f"{validation:.4f}", best=f"{best:.4f}"
            )
            elapsed = elapsed_before + time.perf_counter() - started
            _write_atomically(
                {
                    "format": "stowing-training-state/1", "settings": settings, "model": model.state_dict(),
                    "optimiser": optimiser.state_dict(), "scheduler": scheduler.state_dict(),
                    "numpy_rng": generator.bit_generator.state, "torch_rng": torch.get_rng_state(),
                    "best": best, "best_state": best_state, "stale": stale, "steps": steps_done,
                    "epochs": epochs_run, "elapsed_s": elapsed,
                },
                resume_file,
            )  # fmt: skip
            if (patience is not None and stale >= patience) or (
                time_budget_s is not None and elapsed > time_budget_s
            ):
                break
    finally:
        bar.close()  # its last line ends before any message that follows
    figures = {
        "skill": skill,
        "model": kind,
        "epochs": epochs_run,
        "steps": steps_done,
        "step_budget": steps,
        "best_validation_loss": best,
        "train_time_s": round(elapsed_before + time.perf_counter() - started, 1),
        "train_transitions": len(train_batch),
        "max_train_episodes": max_episodes,
        "mode": mode,
        "episodes_per_batch": episodes_per_batch if mode == "rollout" else None,
        "batch_size": batch_size if mode == "one_step" else None,
        "validation_transitions": len(validation_batch),
        "seed": seed,
        "data": str(data),
        "particle_layout": layout,
        "mass_feature": bool(overrides.get("mass_feature", False)),
        "mass_shuffled": shuffle_mass,
        "resumed": resume,
    }
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    _write_atomically(
        {
            "format": "stowing-dynamics-checkpoint/1",
            "config": model.config.to_dict(),
            "normalisation": normalisation.__dict__,
            "state_dict": best_state or model.state_dict(),
            "gripper_layouts": {label: layout.tolist() for label, layout in layouts.items()},
            "figures": figures,
        },
        out,
    )
    out.with_suffix(".json").write_text(json.dumps(figures, indent=2) + "\n")
    resume_file.unlink(missing_ok=True)
    return figures


def load_planning_model(path: str | Path, *, compile_propagation: bool = False) -> torch.nn.Module:
    """:func:`load_model` for planning: its weights held in the planner's float type on this
    CPU (:func:`models.dynamics.precision.planning_dtype`: bfloat16 where it is native, else
    float32) and, optionally, its message passing ``torch.compile``d.

    A bfloat16 model runs under bfloat16 autocast
    (:func:`models.planning.batched_rollout.rollout_candidates` reads the weights' type),
    which otherwise re-casts each float32 weight (and every sliced one) on every call;
    predictions are bit-identical and plans 5-15 % faster. Such a model must be run under
    bfloat16 autocast.

    Its weights do not require a gradient: planning differentiates the cost with respect
    to the candidates only (gradient descent), and autograd would otherwise also compute
    every layer's weight gradient, a product as large as the layer's own, on every step.
    """
    try:
        dtype = planning_dtype()
    except ValueError as error:  # STOWING_PLANNING_DTYPE: one line, as any loading error
        raise TrainingError(str(error)) from None
    model = load_model(path).to(dtype).requires_grad_(False)
    if compile_propagation:
        model.compile_propagation()
    return model


def _read_checkpoint(path: str | Path) -> object:
    """The plain data of a checkpoint file, read with ``weights_only``: never unpickled.

    A checkpoint of :func:`train` holds only tensors, dicts, lists, numbers and strings, so it
    is read by torch's weights-only unpickler, which builds those and nothing else. A file
    that names any other function or class (what a pickle that runs code does) is refused
    before anything in it runs.

    Raises:
        TrainingError: Missing, not a regular file, or not a weights-only checkpoint.
    """
    if not Path(path).is_file():
        raise TrainingError(f"{path}: checkpoint not found")
    try:
        with warnings.catch_warnings():  # e.g. "Detected pickle protocol 4": a second stderr line
            warnings.simplefilter("ignore")
            return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # noqa: BLE001 - any loading failure means an unusable file
        found = re.search(r"Unsupported global: GLOBAL (\S+)", str(error))
        if found:
            raise TrainingError(
                f"{path}: not a readable checkpoint (refused: it names {found.group(1)}, and a "
                "checkpoint may hold only tensors and plain values; nothing in it was run)"
            ) from None
        raise TrainingError(f"{path}: not a readable checkpoint ({type(error).__name__})") from None


def load_model(path: str | Path, *, test_error: bool = True) -> torch.nn.Module:
    """Loads a checkpoint written by :func:`train`.

    The model gets ``gripper_layouts`` (per key-pose label), ``figures`` (its training run)
    and ``test_mse_mm2`` (its measured test error from ``test_errors.json`` beside it,
    :mod:`models.dynamics.test_errors`; None if not measured). ``test_error=False`` (the evaluator,
    which measures that error) skips it: ``test_mse_mm2`` is None and a checkpoint changed
    since its error was recorded loads.

    Raises:
        TrainingError: Missing file, not one of this project's checkpoints, or (with
            ``test_error``) a checkpoint changed since its test error was recorded.
    """
    checkpoint = _read_checkpoint(path)
    if not isinstance(checkpoint, dict) or checkpoint.get("format") != "stowing-dynamics-checkpoint/1":
        raise TrainingError(f"{path}: not a dynamics checkpoint of this project")
    model = model_from_config(GNNConfig(**checkpoint["config"]), Normalisation(**checkpoint["normalisation"]))
    model.load_state_dict(checkpoint["state_dict"])
    model.eval()
    model.gripper_layouts = {
        label: torch.tensor(layout, dtype=torch.float32)
        for label, layout in checkpoint.get("gripper_layouts", {}).items()
    }
    model.figures = checkpoint.get("figures", {})
    model.test_mse_mm2 = None
    if not test_error:
        return model
    try:
        model.test_mse_mm2 = test_error_of(path)  # None when not measured
    except RecordedErrorsError as error:
        raise TrainingError(str(error)) from None
    return model
