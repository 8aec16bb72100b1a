"""Scoring a plan's candidates in worker processes, one CPU core each.

Why processes: a plan's rollouts are many small tensor operations, and torch's own threads
split each operation between the cores, which scales poorly at these sizes (measured here:
a transport plan on 2 threads took 0.88x the time of the same plan on 1). Two processes of
one thread each, each scoring half of every batch, keep both cores busy on whole batches
(measured 1.03-1.3x faster than 2 threads alternating in one process, up to 2x in
``benchmarks/bench_planning.py``; the two processes slow each other by about a quarter,
sharing caches and memory bandwidth).

Results are bit-identical to scoring in the planning process: a candidate's rollout never
depends on the other rows of its batch, on the batch's size or on the thread count (each
graph is built from its own candidate's state; ``tests/unit/test_rollout_pool.py`` checks
the costs bit for bit), so a pool changes a plan's time, never its outcome.

Lifecycle: :class:`RolloutPool` starts its workers when it is made (forked where that is
safe, in milliseconds; else spawned, a fresh interpreter each that imports torch and the
models once, about 2-4 s, while the caller goes on: :func:`_default_start_method`);
:meth:`RolloutPool.costs` sends each worker a contiguous share of the batch and
gathers the costs in order (:meth:`RolloutPool.descend`: gradient descent's descent, each
worker descending its share of the starts); :meth:`RolloutPool.close` (or leaving its ``with`` block, or
the interpreter exiting) stops them. A model is sent to a worker once, the first time it
is scored there, and is matched by identity afterwards: do not change a model's weights
after its first plan on a pool. A problem (a plan's scene, goal and parameter space) is
sent once per plan and kept for its batches.

Failure: a worker's exception comes back as :class:`RolloutPoolError` naming the worker and
the error; a worker that dies, or does not answer within ``reply_timeout_s``, closes the
pool (:attr:`RolloutPool.broken`) and raises it too. The planner then scores in-process
(:func:`models.planning.planner.plan`), so a plan never fails because a worker did. Workers ignore
SIGINT (the planning process handles it) and exit when the planning process's end of
their pipe closes, so an interrupted run leaves no process behind.
"""

from __future__ import annotations

import collections
import itertools
import logging
import multiprocessing
import os
import pickle
import signal
import threading
import weakref
from typing import Any

import torch

from models.planning.optimisers import Descent, descend_by_rule

MAX_CACHED = 8  # models and problems each worker keeps (a run has one per skill)
LOG = logging.getLogger(__name__)


def available_cores() -> int:
    """The CPU cores this process may run on (its affinity where the platform says)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def _default_start_method() -> str:
    """``fork`` where the platform has it and this process runs no other Python thread,
    else ``spawn``.

    NB: a forked worker starts in milliseconds with everything imported (a spawned one
    imports torch and the models again: 2-4 s, on cores the planning process needs at
    that moment). Forking is safe here because the worker never touches what other threads
    may hold (it runs torch on one thread: torch's own OpenMP pool is never entered, as in
    torch's DataLoader workers), but a process that already runs Python threads could be
    forked while one holds a lock the worker needs, so such a process spawns."""
    if "fork" in multiprocessing.get_all_start_methods() and threading.active_count() == 1:
        return "fork"
    return "spawn"


class RolloutPoolError(RuntimeError):
    """A worker could not score a batch (its error, its exit or its silence)."""


def _worker_main(connection, threads: int, inherited=()) -> None:
    """A worker's loop: messages in, replies out, until the pipe closes or ``close``.

    ``inherited``: the planning process's ends of the pipes, which a forked worker holds
    copies of; closed first, or a pipe would never reach end-of-file when the planning
    process dies (the worker would outlive it).
    """
    for other in inherited:
        other.close()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    torch.set_num_threads(threads)
    from models.planning.costs import candidate_costs, predict  # imported here: a worker pays it at start

    models: collections.OrderedDict[int, Any] = collections.OrderedDict()
    problems: collections.OrderedDict[int, Any] = collections.OrderedDict()
    prefix_caches: dict[tuple[int, int], dict] = {}  # per (model, problem): their shared prefixes
    connection.send(("ready", None))
    while True:
        try:
            message = connection.recv()
        except (EOFError, OSError):
            return
        kind = message[0]
        if kind == "close":
            return
        try:
            if kind == "model":
                _, token, payload = message
                models[token] = pickle.loads(payload)
                _trim(models)
            elif kind == "problem":
                _, token, payload = message
                problems[token] = pickle.loads(payload)
                _trim(problems)
                for key in [key for key in prefix_caches if key[1] not in problems or key[0] not in models]:
                    del prefix_caches[key]
            elif kind == "costs":
                _, model_token, problem_token, normalised = message
                models.move_to_end(model_token)  # least recently used goes first, as the pool tracks
                problems.move_to_end(problem_token)
                cache = prefix_caches.setdefault((model_token, problem_token), {})
                with torch.no_grad():
                    costs = candidate_costs(models[model_token], problems[problem_token], normalised, cache)
                connection.send(("costs", costs))
            elif kind == "descend":
                _, model_token, problem_token, starts, steps, learning_rate, time_left_s, rule, trials = (
                    message
                )
                models.move_to_end(model_token)
                problems.move_to_end(problem_token)
                cache = prefix_caches.setdefault((model_token, problem_token), {})
                model, problem = models[model_token], problems[problem_token]
                with torch.enable_grad():
                    descent = descend_by_rule(
                        lambda u: candidate_costs(model, problem, u, cache),  # noqa: B023 - used here only
                        starts, steps, learning_rate, time_left_s, rule, trials,
                    )  # fmt: skip
                connection.send(("descend", descent))
            elif kind == "predict":
                _, model_token, problem_token, physical = message
                models.move_to_end(model_token)
                problems.move_to_end(problem_token)
                cache = prefix_caches.setdefault((model_token, problem_token), {})
                connection.send(
                    ("predict", predict(models[model_token], problems[problem_token], physical, cache))
                )
            else:
                connection.send(("error", f"unknown message {kind!r}"))
        except Exception as error:  # noqa: BLE001 - every failure goes back to the planner
            connection.send(("error", f"{type(error).__name__}: {error}"))


def _trim(cache: collections.OrderedDict) -> None:
    while len(cache) > MAX_CACHED:
        cache.popitem(last=False)


class RolloutPool:
    """``workers`` processes that score candidate batches (see the module docstring).

    Args:
        workers: Processes (at least 1; a plan's batches are split between them).
        threads_per_worker: torch threads in each (1: one core each).
        reply_timeout_s: How long a batch may take in a worker before the pool gives up on it.

    Raises:
        ValueError: ``workers`` or ``threads_per_worker`` below 1.
    """

    def __init__(
        self,
        workers: int,
        *,
        threads_per_worker: int = 1,
        reply_timeout_s: float = 300.0,
        start_method: str | None = None,
    ):
        if workers < 1 or threads_per_worker < 1:
            raise ValueError(
                f"a rollout pool needs workers >= 1 and threads >= 1, got {workers} and {threads_per_worker}"
            )
        if workers * threads_per_worker > available_cores():
            LOG.warning(
                "%d rollout workers x %d threads on %d cores: they share cores (the same plans, slower)",
                workers, threads_per_worker, available_cores(),
            )  # fmt: skip
        start_method = start_method or _default_start_method()
        context = multiprocessing.get_context(start_method)
        self.start_method = start_method
        self.reply_timeout_s = reply_timeout_s
        self.broken: str | None = None  # why the pool closed itself, if it did
        self._connections = []
        self._processes = []
        for index in range(workers):
            parent_end, child_end = context.Pipe()
            inherited = [*self._connections, parent_end] if start_method == "fork" else []
            process = context.Process(
                target=_worker_main,
                args=(child_end, threads_per_worker, inherited),
                name=f"rollout-worker-{index}",
                daemon=True,
            )
            process.start()
            child_end.close()
            self._connections.append(parent_end)
            self._processes.append(process)
        self._ready = [False] * workers
        self._lock = threading.Lock()  # one batch at a time: the pipes carry one conversation
        self._tokens = itertools.count()
        # id(object) -> (weak or strong reference, token); a live reference keeps ids unique.
        self._model_tokens: dict[int, tuple[weakref.ref, int]] = {}
        self._problem_tokens: collections.OrderedDict[int, tuple[Any, int]] = collections.OrderedDict()
        self._sent: list[collections.OrderedDict[int, None]] = [
            collections.OrderedDict() for _ in range(workers)
        ]
        self._finalizer = weakref.finalize(self, RolloutPool._shutdown, self._connections, self._processes)

    @property
    def workers(self) -> int:
        """The number of worker processes."""
        return len(self._processes)

    def __enter__(self) -> RolloutPool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Stops the workers (idempotent)."""
        self._finalizer()

    @property
    def closed(self) -> bool:
        """The workers are stopped (closed, or broken)."""
        return not self._finalizer.alive

    @staticmethod
    def accepts(model: torch.nn.Module) -> bool:
        """Whether ``model`` can be sent to a worker: not a ``torch.compile``d one (a
        compiled function does not pickle; such a model is scored in the planning process)."""
        return "propagate" not in vars(model)  # compile_propagation puts its function there

    def wait_ready(self) -> None:
        """Blocks until every worker has started (imports done).

        Raises:
            RolloutPoolError: A worker failed to start.
        """
        for index in range(self.workers):
            if not self._ready[index]:
                self._expect(index, "ready")
                self._ready[index] = True

    def costs(self, model: torch.nn.Module, problem, normalised: torch.Tensor) -> torch.Tensor:
        """:func:`models.planning.costs.candidate_costs` of ``normalised`` (B, D), split between
        the workers; (B,) costs, bit-identical to scoring in this process.

        Raises:
            RolloutPoolError: The pool is closed, the model cannot be sent to a process
                (a ``torch.compile``d one), or a worker failed; the last closes the pool.
        """
        with self._lock:
            return self._costs(model, problem, normalised)

    def _costs(self, model: torch.nn.Module, problem, normalised: torch.Tensor) -> torch.Tensor:
        return torch.cat(self._scatter("costs", model, problem, normalised))

    def _scatter(
        self, kind: str, model, problem, rows: torch.Tensor, *arguments, extra_s: float = 0.0
    ) -> list:
        """Sends each worker a contiguous share of ``rows`` as a ``kind`` request (with the
        model and the problem first where it lacks them) and gathers the replies in order.
        Call with the lock held."""
        self._check_open()
        model_token = self._token_of_model(model)
        problem_token = self._token_of_problem(problem)
        shares = [share for share in torch.tensor_split(rows.detach(), self.workers) if len(share)]
        payloads: dict[str, bytes] = {}
        for index, share in enumerate(shares):
            self._ensure_sent(index, model, model_token, problem, problem_token, payloads)
            self._send(index, (kind, model_token, problem_token, share, *arguments))
        return [self._expect(index, kind, extra_s) for index in range(len(shares))]

    def descend(
        self,
        model: torch.nn.Module,
        problem,
        starts: torch.Tensor,
        steps: int,
        learning_rate: float,
        time_left_s: float,
        step_rule: str = "line_search",
        trials: int = 5,
    ) -> Descent:
        """:func:`models.planning.optimisers.descend_by_rule` (``step_rule``, ``trials``) on
        :func:`models.planning.costs.candidate_costs` from ``starts`` (S, D), the starts split between
        the workers, each share descended in its worker (its gradients and points scored
        there too); the same steps as in this process. Where a worker ran out of time first,
        every share is cut to the steps all took.

        Raises:
            RolloutPoolError: As :meth:`costs`.
        """
        with self._lock:
            # A worker starts no step after time_left_s, and one step is like one batch.
            replies = self._scatter(
                "descend", model, problem, starts, steps, learning_rate, time_left_s, step_rule, trials,
                extra_s=time_left_s,
            )  # fmt: skip
        taken = min(len(reply.costs) for reply in replies)
        return Descent(
            torch.cat([reply.costs[:taken] for reply in replies], dim=1),
            torch.cat([reply.points[:taken] for reply in replies], dim=1),
        )

    def predict(self, model: torch.nn.Module, problem, physical: dict[str, float]) -> torch.Tensor:
        """:func:`models.planning.costs.predict` of one physical parameter vector, in the first
        worker (which holds the plan's shared prefix); (M, P, 3), bit-identical.

        Raises:
            RolloutPoolError: As :meth:`costs`.
        """
        with self._lock:
            self._check_open()
            model_token = self._token_of_model(model)
            problem_token = self._token_of_problem(problem)
            self._ensure_sent(0, model, model_token, problem, problem_token, {})
            self._send(0, ("predict", model_token, problem_token, dict(physical)))
            return self._expect(0, "predict")

    def _check_open(self) -> None:
        """Raises :class:`RolloutPoolError` if the pool is closed; waits for its workers' start."""
        if self.closed:
            raise RolloutPoolError(f"the rollout pool is closed{f' ({self.broken})' if self.broken else ''}")
        self.wait_ready()

    def _ensure_sent(
        self, index: int, model, model_token: int, problem, problem_token: int, payloads: dict
    ) -> None:
        """Sends worker ``index`` the model and the problem unless it holds them."""
        for kind, token, value in (("model", model_token, model), ("problem", problem_token, problem)):
            if token in self._sent[index]:
                self._sent[index].move_to_end(token)
                continue
            if kind not in payloads:
                payloads[kind] = pickle.dumps(value)
            self._send(index, (kind, token, payloads[kind]))
            self._sent[index][token] = None
            while len(self._sent[index]) > MAX_CACHED:  # what the worker still holds, roughly
                self._sent[index].popitem(last=False)

    def _token_of_model(self, model) -> int:
        entry = self._model_tokens.get(id(model))
        if entry is None or entry[0]() is not model:
            if not self.accepts(model):
                raise RolloutPoolError("a torch.compile'd model cannot be sent to a worker process")
            entry = (weakref.ref(model), next(self._tokens))
            self._model_tokens[id(model)] = entry
        return entry[1]

    def _token_of_problem(self, problem) -> int:
        entry = self._problem_tokens.get(id(problem))
        if entry is None or entry[0] is not problem:
            entry = (problem, next(self._tokens))  # held, so its id stays unique while cached
            self._problem_tokens[id(problem)] = entry
            while len(self._problem_tokens) > MAX_CACHED:
                self._problem_tokens.popitem(last=False)
        self._problem_tokens.move_to_end(id(problem))
        return entry[1]

    def _send(self, index: int, message) -> None:
        try:
            self._connections[index].send(message)
        except (OSError, ValueError) as error:
            self._processes[index].join(timeout=1.0)
            code = self._processes[index].exitcode
            self._fail(
                index,
                f"exited (exit code {code})"
                if code is not None
                else f"could not be reached ({type(error).__name__})",
            )

    def _expect(self, index: int, kind: str, extra_s: float = 0.0):
        """The payload of worker ``index``'s next reply, which must be ``kind``; any other
        reply (an error), an exit or silence closes the pool: the pipes are out of step.
        ``extra_s``: seconds the reply may take beyond ``reply_timeout_s`` (a descent's)."""
        connection = self._connections[index]
        timeout_s = self.reply_timeout_s + max(0.0, extra_s)
        try:
            if not connection.poll(timeout_s):
                self._fail(index, f"did not answer within {timeout_s:g} s")
            reply_kind, payload = connection.recv()
        except (EOFError, OSError):
            self._processes[index].join(timeout=1.0)
            self._fail(index, f"exited (exit code {self._processes[index].exitcode})")
        if reply_kind == "error":
            self._fail(index, f"failed: {payload}")
        if reply_kind != kind:
            self._fail(index, f"answered {reply_kind!r} where {kind!r} was due")
        return payload

    def _fail(self, index: int, why: str):
        self.broken = f"rollout worker {index} {why}"
        self.close()
        raise RolloutPoolError(self.broken)

    @staticmethod
    def _shutdown(connections, processes) -> None:
        for connection in connections:
            try:
                connection.send(("close",))
            except (OSError, ValueError):
                pass
        for process in processes:
            process.join(timeout=2.0)
            if process.is_alive():
                process.terminate()
                process.join(timeout=2.0)
        for connection in connections:
            connection.close()
