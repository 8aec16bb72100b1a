"""The final-state goal of an episode and the error to it: the RL reward and the paper's metric.

The goal is the one ``executive bench control`` scores every method against: the
demonstration's keyframe after the cell's last skill, mapped onto the episode's *start*
scene (:func:`skills.goals.goals_for` through
:meth:`executive.cell.planning.SkillPlanner.problem`), as particles laid out as the cell's
``ours`` model of that skill sees objects (``corners``: each box's 8 corners). The error of
a scene is over the particles of the objects that have a goal pose (objects the
demonstration has no counterpart for only have to stay, and are not scored): MSE in mm^2
(mean over particles and coordinates), EMD and Chamfer distance in mm
(:mod:`models.dynamics.metrics`).

Lifecycle: :class:`GoalSource` once per environment (it loads the demonstration and the
model that fixes the particle layout); :meth:`GoalSource.goal_for` once per episode, on the
start scene; then :meth:`FinalGoal.mse_mm2` every step and :meth:`FinalGoal.errors` at the end.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from executive.cell.planning import SkillPlanner, load_planner_parts
from executive.cell.skills import CellSkills
from executive.config.loading import LoadedCell
from models.dynamics.metrics import chamfer_mm, emd_mm, mse_mm2
from skills.goals import SkillGoal
from skills.scene import SceneState

GOAL_MODEL_KIND = "ours"  # bench control's goal particles for model-free methods (as for the heuristic)


@dataclass(frozen=True)
class FinalStateError:
    """How far a scene is from the final goal.

    Attributes:
        mse_mm2: Mean squared particle error (mm^2), by particle index.
        emd_mm: Earth mover's distance (mm).
        cd_mm: Chamfer distance (mm).
    """

    mse_mm2: float
    emd_mm: float
    cd_mm: float


class FinalGoal:
    """One episode's goal: per scene object a goal pose (or none), and its goal particles.

    Args:
        skill_goal: The goal of the cell's last skill on the start scene.
        object_names: The scene's objects, in scene order.
        local_particles_m: (M, P, 3): each object's particles in its own frame.
        goal_particles_in_world_m: (M, P, 3): where they should end.
        has_pose: (M,) bool: the object has a goal pose (and is scored).
    """

    def __init__(
        self,
        skill_goal: SkillGoal,
        object_names: tuple[str, ...],
        local_particles_m: np.ndarray,
        goal_particles_in_world_m: np.ndarray,
        has_pose: np.ndarray,
    ):
        self.skill_goal = skill_goal
        self.object_names = object_names
        self.has_pose = np.asarray(has_pose, bool)
        self._local = np.asarray(local_particles_m, np.float64)[self.has_pose]
        self._target = np.asarray(goal_particles_in_world_m, np.float64)[self.has_pose]
        self._scored = tuple(name for name, scored in zip(object_names, self.has_pose) if scored)

    def particles_in_world_m(self, scene: SceneState) -> np.ndarray:
        """The scored objects' particles in ``scene``, shape (K, P, 3), K = ``has_pose.sum()``."""
        by_name = {obj.name: obj for obj in scene.objects}
        return np.stack(
            [
                np.asarray(by_name[name].position_in_world_m) + local @ by_name[name].rotation_in_world().T
                for name, local in zip(self._scored, self._local)
            ]
        )

    def goal_particles_in_world_m(self) -> np.ndarray:
        """The scored objects' goal particles, shape (K, P, 3)."""
        return self._target.copy()

    def mse_mm2(self, scene: SceneState) -> float:
        """The MSE (mm^2) of ``scene`` against the goal (microseconds: used every step)."""
        return mse_mm2(self.particles_in_world_m(scene).reshape(-1, 3), self._target.reshape(-1, 3))

    def errors(self, scene: SceneState) -> FinalStateError:
        """MSE, EMD and Chamfer distance of ``scene`` against the goal."""
        current = self.particles_in_world_m(scene).reshape(-1, 3)
        target = self._target.reshape(-1, 3)
        return FinalStateError(mse_mm2(current, target), emd_mm(current, target), chamfer_mm(current, target))


class GoalSource:
    """Builds each episode's :class:`FinalGoal` for one cell.

    Args:
        cell: The cell (it must name a demonstration that has its last skill).

    Raises:
        executive.cell.open.UnsupportedCellError: No demonstration, or a missing checkpoint.
        KeyError: The demonstration has no keyframe of the cell's last skill.
    """

    def __init__(self, cell: LoadedCell):
        self.cell = cell
        self.last_skill = cell.config.skills[-1].skill
        demonstration, models, _ = load_planner_parts(cell, kind=GOAL_MODEL_KIND)
        if self.last_skill not in demonstration.skills:
            raise KeyError(
                f"the demonstration has no {self.last_skill!r} keyframe "
                f"(it has {', '.join(demonstration.skills)})"
            )
        self.demonstration = demonstration
        self._models = {self.last_skill: models[self.last_skill]}

    def goal_for(self, start: SceneState, skills: CellSkills) -> FinalGoal:
        """The goal of the episode that starts from ``start`` (``skills``: the cell's, for the
        decision context and the parameter space)."""
        planner = SkillPlanner(self.cell, skills, self.demonstration, self._models)
        parts = planner.problem(self.last_skill, start)
        scene = parts.problem.scene
        return FinalGoal(
            parts.goal,
            scene.names,
            scene.object_local_particles.double().numpy(),
            parts.particles_goal.particles.double().numpy(),
            parts.particles_goal.has_pose.numpy(),
        )
