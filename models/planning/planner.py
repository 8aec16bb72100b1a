"""Goal-conditioned parameter search: the learned model's predicted outcome against a keyframe.

Lifecycle of one plan (:func:`plan`): the caller builds a :class:`PlanningProblem` (the
skill's primitive, decision context and parameter space, the scene as particles and the
goal as particles); an optimiser (:mod:`models.planning.optimisers`) proposes normalised parameter
batches; each batch becomes key poses through the primitive's own batched function, is
rolled through the dynamics model (:mod:`models.planning.batched_rollout`) and scored by
:func:`~models.planning.costs.candidate_costs`. The best candidate is returned with its predicted outcome.

The cost is :mod:`models.planning.costs`'.

With a prior (the heuristic), the best candidate replaces it only if the model predicts a
gain larger than its trust margin; with a :class:`SecondOpinion`, a second, independently
trained model must predict a gain larger than its own margin too (a two-model committee:
where two models disagree on which candidate is better, neither prediction is trusted).

With an :class:`Ensemble` (further models of the same skill), the search's best candidates
(``top_k`` of them, by the first model's cost) and the prior's centre are scored by every
model; a candidate's ensemble cost is the members' mean plus ``spread_weight`` times their
standard deviation, and the lowest wins. Its trust margin is the ensemble's disagreement,
in the cost's own units: the best replaces the prior only if the members' mean predicted gain
exceeds ``spread_weight`` times the standard deviation of their gains (the prior's
``margin`` is then not used).

Stopping: a plan checks its stop flag (``plan(stop=...)``, by default the flag of the thread
it runs in, ``threading.current_thread().stop_event``, which the behavior tree's planning
threads have) before each batch, and while it waits for a rollout worker; once it is set the
plan raises :class:`PlanStopped` (within about 50 ms while it waits on a worker, else at the
end of the batch it is scoring in this process).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import torch

from models.planning.costs import (
    PlanningProblem,
    candidate_costs,
    goal_error_mm,
    predict,
)
from models.planning.optimisers import Budget, Descent, Prior, descend_in_groups, optimise
from models.planning.rollout_pool import RolloutPool, RolloutPoolError

LOG = logging.getLogger(__name__)

Stop = threading.Event | Callable[[], bool]
"""A plan's stop flag: an event, or a callable that says whether to stop."""


class PlanStopped(RuntimeError):
    """The plan's stop flag was set: it stopped between batches, with no result."""


def stop_check(stop: Stop | None = None) -> Callable[[], bool]:
    """``stop`` as a callable; None: the calling thread's ``stop_event`` (never, without one)."""
    if stop is None:
        stop = getattr(threading.current_thread(), "stop_event", None)
    if stop is None:
        return lambda: False
    if hasattr(stop, "is_set"):
        return stop.is_set
    return stop


@dataclass(frozen=True)
class SecondOpinion:
    """A second dynamics model that must confirm a plan's predicted gain over the prior.

    Attributes:
        model: The model (any particle count: it has its own problem).
        problem: The same skill, scene, goal and parameter space, sampled for ``model``.
        margin: Its trust margin, cost units (m^2): its own measured test MSE.
    """

    model: torch.nn.Module
    problem: PlanningProblem
    margin: float


@dataclass(frozen=True)
class Ensemble:
    """Further dynamics models of the same skill that re-score a search's best candidates.

    Attributes:
        members: Per further model, the model and its problem (the same skill, scene, goal and
            parameter space, sampled for that model).
        top_k: Candidates of the search (lowest cost by the first model) that the members score.
        spread_weight: A candidate's ensemble cost is mean + ``spread_weight`` x std.
    """

    members: tuple[tuple[torch.nn.Module, PlanningProblem], ...]
    top_k: int = 16
    spread_weight: float = 1.0


@dataclass(frozen=True)
class Plan:
    """The result of one plan.

    Attributes:
        parameters: Physical parameters by name.
        cost: Its cost (m^2, see the module docstring).
        predicted_particles: (M, P, 3), the model's predicted outcome.
        predicted_error_mm: RMS distance of the goal-pose objects' predicted particles to
            their goal, mm.
        evaluated: Candidates evaluated.
        plan_time_s: Wall time of the search.
        optimiser: Which optimiser ran.
        kept_prior: The prior's centre was kept: no candidate was predicted to beat it by
            the prior's trust margin.
        prior_cost: The prior centre's cost (None without a prior).
        history: Best cost after each batch.
        second_opinion_gain: The second opinion's predicted gain of the search's best over
            the prior (cost units; None if it was not asked: no second opinion, or the
            model itself kept the prior).
        vetoed: The second opinion's gain fell short of its margin, so the prior was kept.
        ensemble_size: Models whose costs chose the plan (1 without an ensemble).
        ensemble_spread: Std of the chosen candidate's cost over the ensemble (None without one).
        ensemble_gain: The ensemble's mean predicted gain of its best over the prior (None
            without an ensemble or a prior).
    """

    parameters: dict[str, float]
    cost: float
    predicted_particles: torch.Tensor
    predicted_error_mm: float
    evaluated: int
    plan_time_s: float
    optimiser: str
    history: tuple[float, ...]
    kept_prior: bool = False
    prior_cost: float | None = None
    second_opinion_gain: float | None = None
    vetoed: bool = False
    ensemble_size: int = 1
    ensemble_spread: float | None = None
    ensemble_gain: float | None = None

    @property
    def decision(self) -> str:
        """What the plan did with its prior: ``planned`` (its best candidate replaced it, or
        there was no prior), ``kept`` (no candidate predicted better by the trust margin) or
        ``vetoed`` (the second opinion refused the replacement; the prior was kept)."""
        if self.vetoed:
            return "vetoed"
        return "kept" if self.kept_prior else "planned"


class _Scorer:
    """The search's cost function: in ``pool``'s workers while no gradient is taken, else (or
    once the pool has failed: a warning, and the plan goes on) in this process; and gradient
    descent's descent (:meth:`descend`, by ``budget``'s step rule), in the workers too.

    ``watched`` (the prior's centre, normalised, float64): the optimisers score it as row 0 of
    their first batch, and its cost there is kept (:attr:`watched_cost`), so the plan need not
    score it again. Exact: a candidate's cost does not depend on the rest of its batch.
    """

    def __init__(
        self,
        model,
        problem: PlanningProblem,
        pool: RolloutPool | None,
        watched=None,
        budget: Budget | None = None,
        should_stop: Callable[[], bool] = lambda: False,
    ):
        self.model, self.problem, self.watched = model, problem, watched
        self.budget = budget or Budget()
        self.pool = pool if pool is not None and pool.accepts(model) else None
        self.prefix_cache: dict = {}
        self.watched_cost: float | None = None
        self.should_stop = should_stop
        self.best: list[tuple[float, torch.Tensor]] = []  # the lowest-cost candidates scored so far
        self.keep = 0  # how many of them to keep (an ensemble's top_k)

    def _remember(self, normalised: torch.Tensor, costs: torch.Tensor) -> None:
        """Keeps the ``keep`` lowest-cost candidates scored so far (:attr:`best`)."""
        if self.keep == 0 or not len(normalised):
            return
        values = costs.detach()
        order = torch.argsort(values)[: self.keep]
        merged = self.best + [(float(values[i]), normalised[i].detach().clone()) for i in order]
        self.best = sorted(merged, key=lambda pair: pair[0])[: self.keep]

    def check_stop(self) -> None:
        """Raises :class:`PlanStopped` once the plan's stop flag is set."""
        if self.should_stop():
            raise PlanStopped("the plan was stopped (its stop flag is set)")

    def _pool_failed(self, error: RolloutPoolError, fallback: str) -> None:
        """A pool call failed: the plan stops if it was asked to (a pool closed or a wait cut
        short on purpose is no failure to report), else it goes on in this process."""
        if self.should_stop():
            raise PlanStopped("the plan was stopped (its stop flag is set)") from None
        LOG.warning("%s; %s in the planning process", error, fallback)

    def __call__(self, normalised: torch.Tensor) -> torch.Tensor:
        self.check_stop()
        costs = self._costs(normalised)
        self._remember(normalised, costs)
        if self.watched_cost is None and self.watched is not None and len(normalised):
            if torch.equal(normalised[0].detach(), self.watched):
                self.watched_cost = float(costs[0].detach())
        return costs

    def predict(self, physical: dict[str, float]) -> torch.Tensor:
        """:func:`predict` of ``physical``, in the pool's first worker if there is one (it
        holds the plan's shared prefix and its kernels)."""
        self.check_stop()
        if self.pool is not None and not self.pool.closed:
            try:
                return self.pool.predict(self.model, self.problem, physical, stop=self.should_stop)
            except RolloutPoolError as error:
                self._pool_failed(error, "predicting")
        return predict(self.model, self.problem, physical, self.prefix_cache)

    def descend(self, starts: torch.Tensor, steps: int, learning_rate: float, time_left_s: float) -> Descent:
        """Gradient descent's descent (:func:`models.planning.optimisers.descend_in_groups`, by
        the budget's step rule): its groups split between the pool's workers if there is one
        (the same steps), else in this process."""
        self.check_stop()
        deadline = time.perf_counter() + time_left_s
        rule, trials = self.budget.step_rule, self.budget.line_search_trials
        if self.pool is not None and not self.pool.closed:
            try:
                return self.pool.descend(
                    self.model, self.problem, starts, steps, learning_rate, time_left_s, rule, trials,
                    stop=self.should_stop,
                )  # fmt: skip
            except RolloutPoolError as error:
                self._pool_failed(error, "descending")
        return descend_in_groups(
            self, starts, steps, learning_rate, deadline - time.perf_counter(), rule, trials
        )

    def _costs(self, normalised: torch.Tensor) -> torch.Tensor:
        pool = self.pool
        if pool is not None and not pool.closed and not torch.is_grad_enabled():
            try:
                return pool.costs(self.model, self.problem, normalised, stop=self.should_stop)
            except RolloutPoolError as error:
                self._pool_failed(error, "scoring")
        return candidate_costs(self.model, self.problem, normalised, self.prefix_cache)


def plan(
    model: torch.nn.Module,
    problem: PlanningProblem,
    *,
    optimiser: str,
    budget: Budget,
    seed: int = 0,
    prior: Prior | None = None,
    second_opinion: SecondOpinion | None = None,
    ensemble: Ensemble | None = None,
    pool: RolloutPool | None = None,
    stop: Stop | None = None,
) -> Plan:
    """Searches the skill's parameters whose predicted outcome best matches the goal.

    ``prior``: where the search looks first (:class:`models.planning.optimisers.Prior`, normalised).
    Its centre is kept unless the best candidate is predicted to cost less by more than the
    prior's ``margin``: a model whose predictions are off by more than the gain it predicts
    cannot tell which of the two is better (``Plan.kept_prior``). ``second_opinion`` (with a
    prior only): the best candidate must also beat the prior by the second model's margin
    in that model's prediction, or the prior is kept (``Plan.vetoed``). ``pool``: score the
    search's batches in its worker processes (:mod:`models.planning.rollout_pool`; the same costs bit
    for bit, so the same plan), run gradient descent's descent there (its starts split
    between the workers: :meth:`_Scorer.descend`), and predict the chosen outcome there; the
    second opinion (2 candidates) stays in this process. The prior's cost comes from the
    search's first batch (:class:`_Scorer`). ``stop``: checked before each batch and while a
    worker scores one (None: the calling thread's ``stop_event``, if it has one; see the
    module docstring). ``ensemble``: further models that re-score the search's best
    candidates and decide between them and the prior (module docstring), in this process.

    Raises:
        PlanStopped: The stop flag was set before the plan ended.
    """
    started = time.perf_counter()
    generator = torch.Generator().manual_seed(seed)
    centre = None if prior is None else prior.centre.to(torch.float64)
    score = _Scorer(model, problem, pool, watched=centre, budget=budget, should_stop=stop_check(stop))
    score.keep = ensemble.top_k if ensemble is not None and ensemble.members else 0
    score.check_stop()
    result = optimise(
        optimiser,
        score,
        len(problem.space.names),
        budget,
        generator,
        prior,
        batches_per_call=score.pool.workers if score.pool is not None else 1,
        descend=score.descend,
    )
    chosen, cost, kept_prior, prior_cost = result.parameters.detach(), result.cost, False, None
    if prior is not None:
        prior_cost = score.watched_cost  # scored in the search's first batch
        if prior_cost is None:  # a centre outside the box was clamped there
            with torch.no_grad():
                prior_cost = float(candidate_costs(model, problem, centre[None], score.prefix_cache)[0])
        if score.keep == 0 and cost > prior_cost - prior.margin:
            chosen, cost, kept_prior = prior.centre, prior_cost, True
    ensemble_spread = ensemble_gain = None
    if score.keep:
        score.check_stop()
        chosen, cost, kept_prior, ensemble_spread, ensemble_gain = _ensemble_choice(
            model, problem, ensemble, score, chosen, centre
        )
    second_opinion_gain, vetoed = None, False
    score.check_stop()
    if prior is not None and not kept_prior and second_opinion is not None:
        pair = torch.stack([chosen, prior.centre]).to(torch.float64)
        with torch.no_grad():
            costs = candidate_costs(second_opinion.model, second_opinion.problem, pair)
        second_opinion_gain = float(costs[1] - costs[0])
        if second_opinion_gain < second_opinion.margin:
            chosen, cost, kept_prior, vetoed = prior.centre, prior_cost, True, True
    physical = problem.space.to_physical(chosen.to(torch.float64))
    parameters = {name: float(value) for name, value in zip(problem.space.names, physical)}
    predicted = score.predict(parameters)
    return Plan(
        parameters=parameters,
        cost=cost,
        predicted_particles=predicted,
        predicted_error_mm=goal_error_mm(predicted, problem.goal),
        evaluated=result.evaluated,
        plan_time_s=time.perf_counter() - started,
        optimiser=optimiser,
        history=result.history,
        kept_prior=kept_prior,
        prior_cost=prior_cost,
        second_opinion_gain=second_opinion_gain,
        vetoed=vetoed,
        ensemble_size=1 + (len(ensemble.members) if score.keep else 0),
        ensemble_spread=ensemble_spread,
        ensemble_gain=ensemble_gain,
    )


def _ensemble_choice(model, problem: PlanningProblem, ensemble: Ensemble, score: _Scorer, best, centre):
    """The ensemble's pick among the search's best candidates (and the prior's centre).

    Returns:
        (chosen normalised (D,), its ensemble cost, kept_prior, its cost's std over the
        members, the mean predicted gain over the prior or None without a prior).
    """
    candidates = [normalised for _, normalised in score.best]
    candidates.append(best.to(torch.float64))
    if centre is not None:
        candidates.append(centre)
    batch = torch.stack([c.to(torch.float64) for c in candidates])
    with torch.no_grad():
        costs = torch.stack(
            [candidate_costs(model, problem, batch, score.prefix_cache).double()]
            + [
                candidate_costs(member, member_problem, batch).double()
                for member, member_problem in ensemble.members
            ]
        )  # (E, K)
    weight = ensemble.spread_weight
    mean, spread = costs.mean(0), costs.std(0, unbiased=False)
    upper = mean + weight * spread
    searched = len(candidates) - (centre is not None)
    pick = int(torch.argmin(upper[:searched]))
    if centre is None:
        return batch[pick], float(upper[pick]), False, float(spread[pick]), None
    gains = costs[:, -1] - costs[:, pick]  # per member: the prior's cost minus the pick's
    gain = float(gains.mean())
    if gain - weight * float(gains.std(unbiased=False)) <= 0:  # the members do not agree that it gains
        return centre, float(upper[-1]), True, float(spread[-1]), gain
    return batch[pick], float(upper[pick]), False, float(spread[pick]), gain
