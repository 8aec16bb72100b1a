"""The typed values leaves exchange through the blackboard, and what one attempt asks for.

All are frozen dataclasses: a leaf replaces a value, never mutates it, so every change is a
blackboard write that the run log sees.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

from skills.scene import SceneState

ParameterSource = Literal["planner", "heuristic"]
StepStatus = Literal["not_run", "running", "succeeded", "failed", "interrupted"]


@dataclass(frozen=True)
class PlanBudget:
    """How much search one plan may spend (the cell's ``planner`` section, with overrides).

    Attributes:
        optimizer: ``random_shooting``, ``cem`` or ``gradient_descent``.
        samples: Candidates in total per plan.
        iterations: CEM / gradient iterations.
        time_limit_s: Wall-clock cap per plan (no new batch starts after it), s.
        prior: ``heuristic`` (search around the heuristic first) or ``none``.
        prior_fraction: Share of random samples drawn around the prior.
        prior_spread: Their std, as a fraction of each bound's width.
        trust_margin: ``test_error`` (keep the prior unless the predicted gain exceeds the
            model's test MSE) or ``none``.
        cost: What the plan minimises: ``keyframe`` or ``success`` (models/planning/costs.py).
    """

    optimizer: str
    samples: int
    iterations: int
    time_limit_s: float
    prior: str = "heuristic"
    prior_fraction: float = 0.5
    prior_spread: float = 0.15
    trust_margin: str = "test_error"
    cost: str = "keyframe"


@dataclass(frozen=True)
class SkillRequest:
    """What one Plan / Execute / Verify triple runs, fixed at compile time.

    Attributes:
        skill: ``sweep``, ``push`` or ``transport``.
        source: Where the parameters come from: the planner, or the heuristic baseline.
        bounds: Parameter name -> (min, max) in its unit: the step's, with any overrides.
        budget: The planner budget (unused by heuristic requests).
        max_duration_s: T_skl, the execution time limit (robot clock), s.
    """

    skill: str
    source: ParameterSource
    bounds: tuple[tuple[str, float, float], ...]
    budget: PlanBudget
    max_duration_s: float

    def bounds_dict(self) -> dict[str, tuple[float, float]]:
        """The bounds as ``{name: (min, max)}``."""
        return {name: (low, high) for name, low, high in self.bounds}


@dataclass(frozen=True)
class PlannedParameters:
    """Parameters for one execution, from the planner or the heuristic.

    Attributes:
        skill: The skill they are for.
        source: ``planner`` or ``heuristic``.
        parameters: Physical parameters by name (units in the names).
        cost: The planner's cost (m^2); None for heuristics.
        predicted_error_mm: Predicted RMS distance to the goal, mm; None for heuristics.
        plan_time_s: Wall time of the search, s; None for heuristics.
        evaluated: Candidates evaluated; None for heuristics.
        optimizer: Which optimiser ran; None for heuristics.
        kept_prior: The planner kept its prior (the heuristic): no candidate was predicted
            to beat it by the model's trust margin (or the second opinion did not confirm
            the gain); None for heuristics.
        vetoed: The prior was kept because the second-opinion model did not confirm the
            planned gain; None for heuristics.
        predicted_worst_tilt_deg: The largest predicted final tilt of the objects that must
            end inside the shelf, deg; None for heuristics.
        predicted_success: The plan's predicted outcome passes the success check's tilt and
            protrusion on those objects; None for heuristics.
        ensemble_size: Models whose costs chose the plan; None for heuristics.
        problem: The planner's problem (for the achieved error); opaque to the tree.
    """

    skill: str
    source: ParameterSource
    parameters: dict[str, float]
    cost: float | None = None
    predicted_error_mm: float | None = None
    plan_time_s: float | None = None
    evaluated: int | None = None
    optimizer: str | None = None
    kept_prior: bool | None = None
    vetoed: bool | None = None
    predicted_worst_tilt_deg: float | None = None
    predicted_success: bool | None = None
    ensemble_size: int | None = None
    problem: Any = field(default=None, compare=False, repr=False)

    def summary(self) -> str:
        """One line for people."""
        values = ", ".join(f"{name}={value:.4g}" for name, value in self.parameters.items())
        if self.source == "heuristic":
            return f"heuristic {values}"
        kept = ""
        if self.vetoed:
            kept = " (kept the heuristic prior: the second-opinion model did not confirm the gain)"
        elif self.kept_prior:
            kept = " (kept the heuristic prior: no predicted gain beyond the model's error)"
        return (
            f"cost {self.cost:.5f}, predicted {self.predicted_error_mm:.1f} mm, "
            f"{self.evaluated} candidates in {self.plan_time_s:.1f} s{kept}: {values}"
        )


@dataclass(frozen=True)
class ExecutionResult:
    """How one execution ended.

    Attributes:
        skill: The skill.
        outcome: ``succeeded``, ``failed``, ``timed_out`` or ``canceled``.
        reason: Why it did not succeed; None if it did.
        robot_time_s: Robot time from start to end, s.
        before: The scene when it started.
        after: The scene when it ended.
        hang_length_m: Transport only: the hang length measured after the grasp, m.
    """

    skill: str
    outcome: Literal["succeeded", "failed", "timed_out", "canceled"]
    reason: str | None
    robot_time_s: float
    before: SceneState | None = field(default=None, repr=False)
    after: SceneState | None = field(default=None, repr=False)
    hang_length_m: float | None = None

    def summary(self) -> str:
        """One line for people."""
        reason = f" ({self.reason})" if self.reason else ""
        return f"{self.outcome} after {self.robot_time_s:.1f} s robot time{reason}"


@dataclass(frozen=True)
class Verification:
    """A skill's own check against the cell's thresholds.

    Attributes:
        skill: The skill verified.
        passed: Whether it did what it was for.
        checks: The measurements (see :meth:`executive.cell.skills.CellSkills.checks`).
        summary_text: One line for people, naming the threshold.
        achieved_error_mm: RMS distance of the planned-for objects to their goal after the
            skill, mm; None for heuristic parameters.
    """

    skill: str
    passed: bool
    checks: dict[str, Any]
    summary_text: str
    achieved_error_mm: float | None = None

    def summary(self) -> str:
        """One line for people."""
        return f"{'passed' if self.passed else 'FAILED'}: {self.summary_text}"


@dataclass(frozen=True)
class StepRecord:
    """What one configured step did, across its attempts and fallbacks (the report's entry).

    Attributes:
        skill: The configured step.
        status: ``not_run``, ``running``, ``succeeded``, ``failed`` or ``interrupted``.
        attempts: Attempts started, fallbacks included.
        fallbacks: The fallbacks that ran, in order (``heuristic``, ``replan``, ``sweep`` ...).
        params: Parameters of the step's skill in its last attempt.
        plan_time_s: Planning time of that attempt, s (None for heuristics).
        predicted_error_mm: Its predicted goal error, mm.
        achieved_error_mm: Its achieved goal error, mm.
        parameter_source: Where that attempt's parameters came from: ``planner``,
            ``planner (kept the heuristic prior)``, ``planner (kept the heuristic prior,
            vetoed by the second opinion)`` or ``heuristic``.
        predicted_worst_tilt_deg: That attempt's plan's largest predicted tilt of the objects
            that must end inside the shelf, deg (None for heuristics).
        predicted_success: Whether that plan's predicted outcome passes the success check's
            tilt and protrusion (None for heuristics).
        ensemble_size: Models whose costs chose that plan (None for heuristics).
        reason: Why the last attempt failed.
        checks: The last verification's measurements.
        robot_time_s: Robot time of the last execution, s.
        history: One line per attempt: label and how it ended.
    """

    skill: str
    status: StepStatus = "not_run"
    attempts: int = 0
    fallbacks: tuple[str, ...] = ()
    params: dict[str, float] | None = None
    plan_time_s: float | None = None
    predicted_error_mm: float | None = None
    achieved_error_mm: float | None = None
    parameter_source: str | None = None
    predicted_worst_tilt_deg: float | None = None
    predicted_success: bool | None = None
    ensemble_size: int | None = None
    reason: str | None = None
    checks: dict[str, Any] = field(default_factory=dict)
    robot_time_s: float | None = None
    history: tuple[str, ...] = ()

    def summary(self) -> str:
        """One line for people."""
        fallbacks = f", fallbacks {list(self.fallbacks)}" if self.fallbacks else ""
        return f"{self.status}, {self.attempts} attempt(s){fallbacks}"
