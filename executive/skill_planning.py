"""Planning a cell's skill: the cell, the perceived scene and the demonstration to a plan.

:class:`SkillPlanner` holds the loaded dynamics model of each skill (the shipped defaults
or named checkpoints) and the demonstration; :meth:`SkillPlanner.problem` maps the
demonstration's keyframe onto the current scene (:func:`skills.goals.goals_for`) and
:meth:`SkillPlanner.plan` runs the cell's configured optimiser and budget.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch

from executive.config.loading import LoadedCell
from executive.skill_runner import PRIMITIVES, CellSkills
from models.optimisers import Budget, Prior
from models.planner import Plan, PlanningProblem, goal_error_mm, plan
from models.planning_scene import GoalParticles, goal_particles, planning_scene
from models.training import load_model
from skills.context import SkillContext
from skills.goals import Demonstration, SkillGoal, goals_for
from skills.heuristics import heuristic_parameters
from skills.parameter_spaces import ParameterSpace
from skills.scene import SceneState

CHECKPOINT_DIR = Path(__file__).resolve().parents[1] / "models" / "checkpoints"


def default_checkpoint(skill: str, kind: str) -> Path:
    """The shipped checkpoint of ``kind`` (ours, robocraft, object) for ``skill``."""
    return CHECKPOINT_DIR / f"{skill}_{kind}.pt"


def heuristic_prior(
    skill: str,
    context: SkillContext,
    space: ParameterSpace,
    *,
    fraction: float,
    spread: float,
    model: torch.nn.Module | None = None,
    trust_margin: str = "none",
) -> Prior:
    """The search prior of a plan: the skill's heuristic parameters for ``context``.

    ``trust_margin="test_error"`` sets the prior's margin to ``model``'s measured test MSE
    (``model.test_mse_mm2``, in m^2 like the cost; 0 if it was never measured).
    """
    physical = heuristic_parameters(skill, context, space)
    vector = torch.tensor([physical[name] for name in space.names], dtype=torch.float64)
    margin = 0.0
    if trust_margin == "test_error" and getattr(model, "test_mse_mm2", None) is not None:
        margin = float(model.test_mse_mm2) * 1e-6
    return Prior(centre=space.to_normalised(vector), fraction=fraction, spread=spread, margin=margin)


@dataclass(frozen=True)
class ProblemParts:
    """A planning problem and the goal it came from (for reports)."""

    problem: PlanningProblem
    goal: SkillGoal
    particles_goal: GoalParticles


class SkillPlanner:
    """Plans the skills of one cell against one demonstration.

    Args:
        cell: The cell.
        skills: The cell's skills (parameter spaces, contexts).
        demonstration: The keyframes.
        models: Per skill, a loaded dynamics model.
    """

    def __init__(
        self,
        cell: LoadedCell,
        skills: CellSkills,
        demonstration: Demonstration,
        models: dict[str, torch.nn.Module],
    ):
        self.cell, self.skills, self.demonstration, self.models = cell, skills, demonstration, models

    @classmethod
    def with_checkpoints(
        cls, cell: LoadedCell, skills: CellSkills, demonstration: Demonstration, kind: str = "ours"
    ) -> SkillPlanner:
        """A planner with the shipped ``kind`` checkpoint of every skill of the demonstration."""
        models = {skill: load_model(default_checkpoint(skill, kind)) for skill in demonstration.skills}
        return cls(cell, skills, demonstration, models)

    def problem(self, skill: str, scene: SceneState) -> ProblemParts:
        """The planning problem of ``skill`` from ``scene``."""
        model = self.models[skill]
        particles = getattr(model.config, "particles_per_object", None) or 32
        goal = goals_for(self.demonstration, skill, scene)
        planning = planning_scene(scene, particles)
        particles_goal = goal_particles(planning, goal, item_inside=skill == "transport")
        problem = PlanningProblem(
            primitive=PRIMITIVES[skill],
            context=self.skills.context(scene),
            space=self.skills.space(skill),
            scene=planning,
            goal=particles_goal,
            shelf=scene.shelf,
        )
        return ProblemParts(problem, goal, particles_goal)

    def budget(self, skill: str, scale: float = 1.0) -> tuple[str, Budget]:
        """The cell's optimiser and budget for ``skill`` (``scale`` multiplies the samples)."""
        config = self.cell.config.planner
        return config.optimizer, Budget(
            samples=max(1, int(config.samples * scale)),
            iterations=config.iterations,
            time_limit_s=config.time_limit_s,
        )

    def prior(self, parts: ProblemParts, prior: str | None = None, settings=None) -> Prior | None:
        """The search prior for ``parts``.

        ``settings``: anything with the planner section's ``prior``, ``prior_fraction``,
        ``prior_spread`` and ``trust_margin`` (default: the cell's ``planner``; the tree
        passes its request's budget); ``prior`` overrides its ``prior``.
        """
        config = settings or self.cell.config.planner
        if (prior or config.prior) == "none":
            return None
        problem = parts.problem
        return heuristic_prior(
            problem.primitive.name,
            problem.context,
            problem.space,
            fraction=config.prior_fraction,
            spread=config.prior_spread,
            model=self.models[problem.primitive.name],
            trust_margin=config.trust_margin,
        )

    def plan(
        self, skill: str, scene: SceneState, *, scale: float = 1.0, seed: int = 0, prior: str | None = None
    ) -> tuple[Plan, ProblemParts]:
        """Plans ``skill`` from ``scene`` with the cell's budget (times ``scale``) and prior."""
        parts = self.problem(skill, scene)
        optimiser, budget = self.budget(skill, scale)
        result = plan(
            self.models[skill],
            parts.problem,
            optimiser=optimiser,
            budget=budget,
            seed=seed,
            prior=self.prior(parts, prior),
        )
        return result, parts

    @staticmethod
    def particles_of(scene: SceneState, parts: ProblemParts) -> torch.Tensor:
        """The particles (M, P, 3) of ``scene``'s objects, as the problem's scene samples them."""
        return planning_scene(scene, parts.problem.scene.object_particles.shape[1]).object_particles

    def achieved_error_mm(self, parts: ProblemParts, scene_after: SceneState) -> float:
        """RMS distance (mm) of the goal-pose objects to their goal in the scene after the skill."""
        return goal_error_mm(self.particles_of(scene_after, parts), parts.particles_goal)
