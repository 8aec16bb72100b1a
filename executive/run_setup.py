"""What a run needs besides the tree: support checks, the planner's parts, goal errors.

:func:`check_supported` refuses what this build cannot serve (the zenoh robot),
:func:`load_planner_parts` loads the demonstration and the per-skill dynamics models of a
planned run (the shipped checkpoints of ``model.kind``, or ``model.checkpoints``;
compiled with ``model.compile``), and
:func:`start_pool` starts the worker processes of ``planner.workers``, and
:func:`fill_goal_errors` writes each object's distance to the last planned step's goal into
a run report. The run itself is the behavior tree's (:mod:`executive.tree.runner`).
"""

from __future__ import annotations

from typing import Any

from executive.config.loading import LoadedCell


class UnsupportedCellError(Exception):
    """The cell is valid but asks for something this build cannot do yet."""


def check_supported(cell: LoadedCell) -> None:
    """Raises :class:`UnsupportedCellError` naming the field this build cannot serve."""
    config = cell.config
    if config.backend.kind != "sim":
        raise UnsupportedCellError(
            "backend.kind: 'zenoh' is valid but the zenoh robot backend is not implemented yet; use 'sim'"
        )


def load_planner_parts(cell: LoadedCell, kind: str | None = None):
    """The demonstration and the per-skill dynamics models a planned run needs.

    Returns:
        (demonstration, models, second_opinions): the models by skill, and by skill the
        second-opinion models of the cell's ``model.second_opinion`` (empty without one, or
        when ``kind`` is not the cell's own model kind: the committee belongs to that model).

    Raises:
        UnsupportedCellError: No demonstration is configured, or a checkpoint is missing.
    """
    from executive.demonstrations import DemonstrationError, load_demonstration
    from executive.skill_planning import default_checkpoint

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
    own_kind = kind == config.model.kind
    models, second_opinions = {}, {}
    for step in config.skills:
        path = (
            cell.resolve(config.model.checkpoints[step.skill])
            if step.skill in config.model.checkpoints and own_kind
            else default_checkpoint(step.skill, kind)
        )
        models[step.skill] = _load(path, config.model.compile)
        if config.model.second_opinion is not None and own_kind:
            path = default_checkpoint(step.skill, config.model.second_opinion)
            second_opinions[step.skill] = _load(path, compile_propagation=False)  # 2 candidates a plan
    return demonstration, models, second_opinions


def start_pool(cell: LoadedCell, workers: int | None = None):
    """A :class:`models.planning.rollout_pool.RolloutPool` of ``workers`` processes (default: the
    cell's ``planner.workers``), or None for 0. The caller closes it."""
    from models.planning.rollout_pool import RolloutPool

    workers = cell.config.planner.workers if workers is None else workers
    return RolloutPool(workers) if workers > 0 else None


def _load(path, compile_propagation: bool):
    from models.dynamics.training import TrainingError, load_planning_model

    try:
        return load_planning_model(path, compile_propagation=compile_propagation)
    except TrainingError as error:
        raise UnsupportedCellError(f"model: {error}") from None


def fill_goal_errors(report: dict[str, Any], planner, parts, scene) -> None:
    """Per object, the RMS distance (mm) of its particles to the last planned step's goal."""
    from models.planning.costs import goal_error_mm
    from models.planning.scene import GoalParticles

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
