"""Black-box and gradient optimisers over a skill's normalised parameters, one interface.

Each optimiser minimises ``cost(u)`` for u in the box [-1, 1]^D (a skill's normalised
parameters, :class:`skills.parameter_spaces.ParameterSpace`), given a budget of candidate
evaluations. ``cost`` takes a batch (B, D) and returns (B,) costs; for gradient descent it
must be differentiable. Every candidate a method evaluates counts against its budget
(for CEM summed over iterations; for gradient descent every start at every step).

- :func:`random_shooting`: uniform samples, keep the best (the paper's planner).
- :func:`cross_entropy_method`: a Gaussian refit to the elite fraction each iteration.
- :func:`gradient_descent`: the best of a random batch, then, from several starts, a
  gradient of the cost and a line search along it (:func:`line_search_descent`, the
  default) or Adam steps (:func:`adam_descent`), clamped to the box.

A :class:`Prior` (optional, every method) replaces a share of the random samples with
Gaussian samples around a known-reasonable point (the skill's heuristic for the scene), and
evaluates that point itself first. Uniform samples alone rarely land in a narrow good
region: a useful sweep needs its start, distance and tilt each within a few percent of
their range, about 1 in 3,000 uniform samples.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from dataclasses import dataclass

import torch

Cost = Callable[[torch.Tensor], torch.Tensor]
OPTIMISERS = ("random_shooting", "cem", "gradient_descent")
STEP_RULES = ("line_search", "adam")


@dataclass(frozen=True)
class Budget:
    """How much one plan may spend.

    Attributes:
        samples: Candidate evaluations in total.
        iterations: CEM iterations (gradient descent's steps follow from ``samples``,
            ``descent_share`` and ``starts``).
        time_limit_s: Stop starting new batches after this long (the best so far is kept).
        elite_fraction: CEM's elite share of each iteration.
        starts: Gradient descent's parallel starts. 32: a step's forward and backward pass
            is latency-bound at these sizes, so 32 starts x 15 steps took 1.4-1.5x less
            time than 16 x 31 (both at a descent share of 0.5) and found costs as low or
            lower in 8 of 9 plans (shelf_035 seeds 0-2 of each skill, the shipped models on
            a 2-worker pool; benchmarks/README.md, "Gradient descent's settings").
        learning_rate: Gradient descent's step size (normalised units): Adam's, or the line
            search's spacing (its k-th trial lies k of these along the gradient's direction).
        descent_share: Gradient descent's share of ``samples`` spent on its steps x starts
            (the rest is its random batch, scored without a gradient). 0.2 (6 steps of 32
            starts in 1,000): a candidate with a gradient costs 2.2-2.5x one without (the
            backward pass costs about what the forward does), and on 18 plans (shelf_035 seeds
            0-5 of each skill, the shipped models on a 2-worker pool, no prior)
            0.2 found costs within 1 % of 0.5's on average (within -5 to +6 % per plan) in
            1.5x less time; 0.1 was 0.7-2 % worse, random shooting alone 2.6-4.5 % worse.
            Around the cells' heuristic prior: within 2 % per skill (geometric means).
        step_rule: How gradient descent uses its steps (:data:`STEP_RULES`):
            ``line_search`` (:func:`line_search_descent`: per round, one gradient and
            ``line_search_trials`` points along it, scored together without a gradient) or
            ``adam`` (:func:`adam_descent`: every step but the last takes a gradient). A
            candidate with a gradient costs 2.1-3.2x one without at 8-64 candidates (transport,
            one thread), so the line search spends 1 of each 6 steps on a gradient, not 5 of
            6: its plans took 0.70-0.79x Adam's time (around the cells' prior), and found
            costs within about 1 % of Adam's (2 % lower on transport) on 36 plans
            (shelf_035, seeds 0-11 of each skill, the shipped models on a 2-worker pool, no
            prior; benchmarks/README.md, "Gradient descent's settings").
        line_search_trials: The line search's points per gradient (a round is one gradient
            and this many points: 5, so the default budget's 6 steps are one round, whose
            farthest point lies 5 learning rates away, as far as Adam's 5 steps can go).
    """

    samples: int = 1000
    iterations: int = 5
    time_limit_s: float = 60.0
    elite_fraction: float = 0.1
    starts: int = 32
    learning_rate: float = 0.05
    descent_share: float = 0.2
    step_rule: str = "line_search"
    line_search_trials: int = 5

    def __post_init__(self):
        if not 0 < self.descent_share < 1:
            raise ValueError(f"descent_share must lie in (0, 1), got {self.descent_share}")
        _check_step_rule(self.step_rule)
        if self.line_search_trials < 1:
            raise ValueError(f"line_search_trials must be at least 1, got {self.line_search_trials}")


@dataclass(frozen=True)
class Prior:
    """Where to look first.

    Attributes:
        centre: (D,) normalised point, evaluated first.
        fraction: Share of each batch of random samples drawn around it instead (0-1).
        spread: Std of those samples per dimension, as a fraction of the box's width (the
            box [-1, 1] is 2 wide, so 0.15 is a std of 0.3 normalised).
        margin: Trust margin in cost units: :func:`models.planning.planner.plan` keeps the centre
            unless the best candidate is predicted to cost at least this much less.
    """

    centre: torch.Tensor
    fraction: float = 0.5
    spread: float = 0.15
    margin: float = 0.0


@dataclass(frozen=True)
class OptimiserResult:
    """The best parameters found.

    Attributes:
        parameters: (D,) normalised.
        cost: Its cost.
        evaluated: Candidates evaluated.
        history: Best cost after each batch (for plots and tests).
    """

    parameters: torch.Tensor
    cost: float
    evaluated: int
    history: tuple[float, ...]


def _uniform(count: int, dimension: int, generator: torch.Generator) -> torch.Tensor:
    return torch.rand(count, dimension, generator=generator, dtype=torch.float64) * 2 - 1


def random_candidates(
    count: int, dimension: int, generator: torch.Generator, prior: Prior | None, *, first: bool
) -> torch.Tensor:
    """``count`` random candidates (count, D): uniform, or partly around ``prior``.

    Without a prior the draws are exactly :func:`_uniform`'s. With one, the first
    ``round(fraction * count)`` rows are the prior's Gaussian samples (clamped to the box),
    and on the ``first`` batch row 0 is the prior's centre itself.
    """
    u = _uniform(count, dimension, generator)
    if prior is None or count == 0:
        return u
    near = int(round(prior.fraction * count))
    if near:
        noise = torch.randn(near, dimension, generator=generator, dtype=torch.float64)
        centre = prior.centre.to(torch.float64)
        u[:near] = (centre + 2 * prior.spread * noise).clamp(-1, 1)
    if first:
        u[0] = prior.centre.to(torch.float64).clamp(-1, 1)
    return u


def random_shooting(
    cost: Cost,
    dimension: int,
    budget: Budget,
    generator: torch.Generator,
    prior: Prior | None = None,
    *,
    batches_per_call: int = 1,
) -> OptimiserResult:
    """Uniform samples in the box (partly around ``prior``), in batches of 100; the best one.

    ``batches_per_call``: score this many batches in one call of ``cost`` (a rollout pool
    splits one call between its workers). The batches are drawn exactly as one by one, and
    the best, the history (one entry per batch) and so the result are the same; only the
    time limit is checked less often (between calls).
    """
    started = time.perf_counter()
    best_u, best_cost, evaluated, history = None, float("inf"), 0, []
    batch = max(1, min(budget.samples, 100))  # the time limit is checked between calls
    while evaluated < budget.samples and (
        evaluated == 0 or time.perf_counter() - started < budget.time_limit_s
    ):
        batches, drawn = [], evaluated
        for _ in range(max(1, batches_per_call)):
            if drawn >= budget.samples:
                break
            batches.append(
                random_candidates(
                    min(batch, budget.samples - drawn), dimension, generator, prior, first=drawn == 0
                )
            )
            drawn += len(batches[-1])
        with torch.no_grad():
            all_costs = cost(torch.cat(batches))
        for u, costs in zip(batches, torch.split(all_costs, [len(b) for b in batches])):
            evaluated += len(u)
            index = int(torch.argmin(costs))
            if float(costs[index]) < best_cost:
                best_u, best_cost = u[index], float(costs[index])
            history.append(best_cost)
    return OptimiserResult(best_u, best_cost, evaluated, tuple(history))


def cross_entropy_method(
    cost: Cost, dimension: int, budget: Budget, generator: torch.Generator, prior: Prior | None = None
) -> OptimiserResult:
    """``iterations`` rounds of samples/iterations candidates from a refitted Gaussian.

    The first round is half uniform over the box and half around the box's centre, or
    with a ``prior``, around the prior (its share of the round).
    """
    started = time.perf_counter()
    per_iteration = max(2, budget.samples // max(1, budget.iterations))
    elites = max(1, int(round(per_iteration * budget.elite_fraction)))
    mean = torch.zeros(dimension, dtype=torch.float64)
    std = torch.full((dimension,), 0.6, dtype=torch.float64)
    best_u, best_cost, evaluated, history = None, float("inf"), 0, []
    for iteration in range(budget.iterations):
        if iteration and time.perf_counter() - started > budget.time_limit_s:
            break
        count = min(per_iteration, budget.samples - evaluated)
        if count <= 0:
            break
        noise = torch.randn(count, dimension, generator=generator, dtype=torch.float64)
        u = (mean + std * noise).clamp(-1, 1)
        if iteration == 0:
            if prior is None:
                u[: count // 2] = _uniform(count // 2, dimension, generator)  # cover the box once
            else:
                u = random_candidates(count, dimension, generator, prior, first=True)
        with torch.no_grad():
            costs = cost(u)
        evaluated += count
        order = torch.argsort(costs)
        if float(costs[order[0]]) < best_cost:
            best_u, best_cost = u[order[0]], float(costs[order[0]])
        elite = u[order[:elites]]
        mean = elite.mean(0)
        std = (elite.std(0, unbiased=False) if elites > 1 else std * 0.5).clamp_min(0.02)
        history.append(best_cost)
    return OptimiserResult(best_u, best_cost, evaluated, tuple(history))


@dataclass(frozen=True)
class Descent:
    """What a descent (:func:`adam_descent`, :func:`line_search_descent`) saw: at each step,
    the point it scored for every start and that point's cost.

    Attributes:
        costs: (T, S) for T steps taken (T is less than asked where the time ran out).
        points: (T, S, D), normalised.
    """

    costs: torch.Tensor
    points: torch.Tensor


Descend = Callable[[torch.Tensor, int, float, float], Descent]
"""``descend(starts, steps, learning_rate, time_left_s)``: a descent from ``starts``."""


def adam_descent(
    cost: Cost, starts: torch.Tensor, steps: int, learning_rate: float, time_left_s: float
) -> Descent:
    """Adam on the sum of ``cost`` from ``starts`` (S, D), clamped to the box after each step.

    A start's gradient is its own cost's alone (the costs of a batch do not depend on each
    other's rows) and Adam's update is elementwise, so the starts may be split between
    processes and each share descended apart (:meth:`models.planning.rollout_pool.RolloutPool.descend`):
    the same steps. Starts no new step after ``time_left_s``.

    The last step only scores its points, without a gradient: the update after it would
    never be scored, so its backward pass would be wasted.
    """
    deadline = time.perf_counter() + time_left_s
    variables = starts.detach().clone().requires_grad_(True)
    optimiser = torch.optim.Adam([variables], lr=learning_rate)
    costs, points = [], []
    for step in range(steps):
        if time.perf_counter() > deadline:
            break
        if step == steps - 1:
            with torch.no_grad():
                costs.append(cost(variables.detach()).clone())
            points.append(variables.detach().clone())
            break
        step_costs = cost(variables)
        costs.append(step_costs.detach().clone())
        points.append(variables.detach().clone())
        optimiser.zero_grad()
        step_costs.sum().backward()
        optimiser.step()
        with torch.no_grad():
            variables.clamp_(-1, 1)
    return _stacked(costs, points, starts)


def line_search_descent(
    cost: Cost,
    starts: torch.Tensor,
    steps: int,
    learning_rate: float,
    time_left_s: float,
    trials: int = 5,
) -> Descent:
    """Rounds of one gradient and a line search along it, from ``starts`` (S, D).

    A round takes every start's cost and gradient g at its point u, then scores ``trials``
    points u + k * learning_rate * d, k = 1 .. trials, clamped to the box, along the
    direction d = -g / max|g| (the negative gradient scaled so its largest component is 1;
    a zero gradient gives no move, a non-finite component none along it), all S x trials of
    them in one call without a gradient. The next round starts from each start's best point
    so far. Its spacing is that round's times 2 where the farthest point was the best (the
    line goes on), over ``trials + 1`` where none beat u (the minimum along it is nearer
    than one spacing), else the same.

    Each round is ``trials + 1`` of the ``steps``; a last round gets the steps left (at
    least 2). As :func:`adam_descent`: a start's costs, gradient and points are its own, so
    the starts may be split between processes with the same result; no new round starts
    after ``time_left_s``.

    Returns:
        One row per step: a round's points u, then its trial points k = 1 .. trials.
    """
    deadline = time.perf_counter() + time_left_s
    points = starts.detach().clone()
    spacing = torch.full((len(points), 1), float(learning_rate), dtype=points.dtype)
    rows_costs, rows_points = [], []
    left = steps
    while left >= 2 and time.perf_counter() <= deadline:
        count = min(trials, left - 1)
        variables = points.clone().requires_grad_(True)
        costs = cost(variables)
        costs.sum().backward()
        # A non-finite component (e.g. 0 x inf) moves nothing along it, not to NaN points.
        gradient = torch.nan_to_num(variables.grad.detach(), nan=0.0, posinf=0.0, neginf=0.0)
        costs = costs.detach().clone()
        scale = gradient.abs().amax(dim=-1, keepdim=True)
        direction = torch.where(scale > 0, -gradient / scale.clamp_min(torch.finfo(gradient.dtype).tiny), 0.0)
        k = torch.arange(1, count + 1, dtype=points.dtype)[:, None, None]  # (count, 1, 1)
        candidates = (points[None] + k * spacing[None] * direction[None]).clamp(-1, 1)  # (count, S, D)
        with torch.no_grad():
            trial_costs = cost(candidates.reshape(-1, points.shape[-1])).reshape(count, -1).clone()
        rows_costs += [costs, *trial_costs]
        rows_points += [points.clone(), *candidates]
        best_trial = trial_costs.argmin(dim=0)  # (S,)
        improved = trial_costs.gather(0, best_trial[None])[0] < costs
        farthest = improved & (best_trial == count - 1)
        chosen = candidates[best_trial, torch.arange(len(points))]
        points = torch.where(improved[:, None], chosen, points)
        factor = torch.where(farthest, 2.0, torch.where(improved, 1.0, 1.0 / (trials + 1)))
        spacing = spacing * factor[:, None].to(spacing.dtype)
        left -= count + 1
    return _stacked(rows_costs, rows_points, starts)


def _stacked(costs: list[torch.Tensor], points: list[torch.Tensor], starts: torch.Tensor) -> Descent:
    """The :class:`Descent` of per-step rows (S,) and (S, D); empty (0 steps) if there are none."""
    if not costs:
        return Descent(starts.new_zeros(0, len(starts)), starts.new_zeros(0, *starts.shape))
    return Descent(torch.stack(costs), torch.stack(points))


def descend_by_rule(
    cost: Cost,
    starts: torch.Tensor,
    steps: int,
    learning_rate: float,
    time_left_s: float,
    step_rule: str = "line_search",
    trials: int = 5,
) -> Descent:
    """The descent ``step_rule`` names (:data:`STEP_RULES`), from ``starts`` on ``cost``
    (``trials``: the line search's points per gradient).

    Raises:
        ValueError: Unknown rule.
    """
    if step_rule == "line_search":
        return line_search_descent(cost, starts, steps, learning_rate, time_left_s, trials)
    _check_step_rule(step_rule)
    return adam_descent(cost, starts, steps, learning_rate, time_left_s)


DESCENT_GROUP = 16
"""Starts descended together, in one batch. A start's steps depend on the batch it is rolled
in (the kernels' shapes set the float rounding on some CPUs: float32 on an AVX2 one), so
whoever runs a descent splits its starts into these groups the same way: this process one
group after another (:func:`descend_in_groups`), a rollout pool whole groups per worker. The
plan is then the same bit for bit with a pool or without, for any number of workers."""


def joined_descents(parts: list[Descent]) -> Descent:
    """The descents of consecutive groups of starts as one, cut to the steps all took."""
    taken = min(len(part.costs) for part in parts)
    return Descent(
        torch.cat([part.costs[:taken] for part in parts], dim=1),
        torch.cat([part.points[:taken] for part in parts], dim=1),
    )


def descend_in_groups(
    cost: Cost,
    starts: torch.Tensor,
    steps: int,
    learning_rate: float,
    time_left_s: float,
    step_rule: str = "line_search",
    trials: int = 5,
) -> Descent:
    """:func:`descend_by_rule` on each :data:`DESCENT_GROUP` of ``starts`` (S, D) in turn, each
    group given an equal share of the time left; joined (:func:`joined_descents`)."""
    deadline = time.perf_counter() + time_left_s
    groups = [slice(first, first + DESCENT_GROUP) for first in range(0, len(starts), DESCENT_GROUP)]
    parts = []
    for index, rows in enumerate(groups):
        share_s = (deadline - time.perf_counter()) / (len(groups) - index)
        parts.append(descend_by_rule(cost, starts[rows], steps, learning_rate, share_s, step_rule, trials))
    return joined_descents(parts)


def _check_step_rule(step_rule: str) -> None:
    """Raises ValueError, one line, unless ``step_rule`` is one of :data:`STEP_RULES`."""
    if step_rule not in STEP_RULES:
        raise ValueError(f"unknown step_rule {step_rule!r} (expected one of {', '.join(STEP_RULES)})")


def gradient_descent(
    cost: Cost,
    dimension: int,
    budget: Budget,
    generator: torch.Generator,
    prior: Prior | None = None,
    *,
    descend: Descend | None = None,
) -> OptimiserResult:
    """Random candidates (partly around ``prior``), then a descent from the best ``starts``
    of them (``budget.step_rule``'s: :func:`descend_by_rule`).

    ``descend(starts, steps, learning_rate, time_left_s)``: runs that descent
    (:func:`descend_in_groups` on ``cost`` when None; a rollout pool splits the groups between
    its workers, with the same result: :meth:`models.planning.planner._Scorer.descend`).
    """
    started = time.perf_counter()
    descent_samples = max(1, round(budget.samples * budget.descent_share))
    starts = min(budget.starts, descent_samples)  # a step of more starts would overrun the budget
    initial_count = max(starts, budget.samples - descent_samples)
    u = random_candidates(initial_count, dimension, generator, prior, first=True)
    with torch.no_grad():
        costs = cost(u)
    evaluated = initial_count
    order = torch.argsort(costs)
    best_u, best_cost = u[order[0]], float(costs[order[0]])
    history = [best_cost]
    steps = max(1, (budget.samples - evaluated) // starts)
    descend = descend or functools.partial(
        descend_in_groups, cost, step_rule=budget.step_rule, trials=budget.line_search_trials
    )
    descent = descend(
        u[order[:starts]].clone(),
        steps,
        budget.learning_rate,
        budget.time_limit_s - (time.perf_counter() - started),
    )
    for values, points in zip(descent.costs, descent.points):
        evaluated += starts
        index = int(torch.argmin(values))
        if float(values[index]) < best_cost:
            best_u, best_cost = points[index].clone(), float(values[index])
        history.append(best_cost)
    return OptimiserResult(best_u, best_cost, evaluated, tuple(history))


def optimise(
    name: str,
    cost: Cost,
    dimension: int,
    budget: Budget,
    generator: torch.Generator,
    prior: Prior | None = None,
    *,
    batches_per_call: int = 1,
    descend: Descend | None = None,
) -> OptimiserResult:
    """Runs the named optimiser (one of :data:`OPTIMISERS`), optionally with a ``prior``.

    ``batches_per_call``: random shooting scores that many of its batches per call (the
    same result; see :func:`random_shooting`); the others' batches are their iterations.
    ``descend``: gradient descent's descent (see :func:`gradient_descent`).

    Raises:
        ValueError: Unknown name.
    """
    methods = {
        "random_shooting": random_shooting,
        "cem": cross_entropy_method,
        "gradient_descent": gradient_descent,
    }
    if name not in methods:
        raise ValueError(f"unknown optimiser {name!r} (expected one of {', '.join(OPTIMISERS)})")
    if name == "random_shooting":
        return random_shooting(cost, dimension, budget, generator, prior, batches_per_call=batches_per_call)
    if name == "gradient_descent":
        return gradient_descent(cost, dimension, budget, generator, prior, descend=descend)
    return methods[name](cost, dimension, budget, generator, prior)
