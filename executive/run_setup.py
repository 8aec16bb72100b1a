"""What a run needs besides the tree: support checks, the planner's parts, goal errors.

:func:`check_supported` refuses what this build cannot serve (the zenoh robot),
:func:`load_planner_parts` loads the demonstration and the per-skill dynamics models of a
planned run (the shipped checkpoints of ``model.kind``, or ``model.checkpoints``;
compiled with ``model.compile``), and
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

    Raises:
        UnsupportedCellError: No demonstration is configured, or a checkpoint is missing.
    """
    from executive.demonstrations import DemonstrationError, load_demonstration
    from executive.skill_planning import default_checkpoint
    from models.training import TrainingError, load_model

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
    models = {}
    for step in config.skills:
        path = (
            cell.resolve(config.model.checkpoints[step.skill])
            if step.skill in config.model.checkpoints and kind == config.model.kind
            else default_checkpoint(step.skill, kind)
        )
        try:
            models[step.skill] = load_model(path)
        except TrainingError as error:
            raise UnsupportedCellError(f"model: {error}") from None
        if config.model.compile:
            models[step.skill].compile_propagation()
    return demonstration, models


def fill_goal_errors(report: dict[str, Any], planner, parts, scene) -> None:
    """Per object, the RMS distance (mm) of its particles to the last planned step's goal."""
    from models.planner import goal_error_mm
    from models.planning_scene import GoalParticles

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
