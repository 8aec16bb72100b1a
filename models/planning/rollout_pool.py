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
graph is built from its own candidate's state; ``tests/sim/test_rollout_pool.py`` checks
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
SIGINT (the planning process handles it; SIGINT is blocked while they start, so a Ctrl-C
at that moment reaches neither a forked nor a spawned one) and exit when the planning
process's end of their pipe closes, so an interrupted run leaves no process behind.

Stopping: ``costs``, ``descend`` and ``predict`` take a ``stop`` callable, checked every
:data:`STOP_POLL_S` while the workers score; once it says stop they raise
:class:`RolloutPoolStopped` at once and the pool stays open (the abandoned replies are
discarded before a worker's next request). :meth:`RolloutPool.close` kills a worker still
busy with a request instead of waiting for it, and a call cut short by ``close`` says the
pool was closed, not that its worker "exited".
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
import time
import weakref
from collections.abc import Callable
from typing import Any

import torch

from models.planning.optimisers import DESCENT_GROUP, Descent, descend_in_groups, joined_descents

MAX_CACHED = 8  # models and problems each worker keeps (a run has one per skill)
STOP_POLL_S = 0.05  # while waiting for a worker, check the caller's stop flag this often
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


class RolloutPoolStopped(RolloutPoolError):
    """The caller's stop flag was set while the workers scored: no result, the pool stays open."""


def _worker_main(connection, threads: int, inherited=()) -> None:
    """A worker's loop: messages in, replies out, until the pipe closes or ``close``.

    ``inherited``: the planning process's ends of the pipes, which a forked worker holds
    copies of; closed first, or a pipe would never reach end-of-file when the planning
    process dies (the worker would outlive it).
    """
    for other in inherited:
        other.close()
    # Ctrl-C reaches the whole process group: the planning process decides (it stops its
    # plans, then closes the pool). Blocked since the fork (RolloutPool.__init__); ignored now.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    torch.set_num_threads(threads)
    from models.planning.costs import candidate_costs, predict  # imported here: a worker pays it at start

    models: collections.OrderedDict[int, Any] = collections.OrderedDict()
    problems: collections.OrderedDict[int, Any] = collections.OrderedDict()
    prefix_caches: dict[tuple[int, int], dict] = {}  # per (model, problem): their shared prefixes
    try:
        _serve(connection, models, problems, prefix_caches, candidate_costs, predict)
    except (BrokenPipeError, EOFError, OSError):
        return  # the planning process is gone: nobody to answer


def _serve(connection, models, problems, prefix_caches, candidate_costs, predict) -> None:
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
                    descent = descend_in_groups(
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
        except OSError:
            raise  # the pipe: handled by the caller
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
        # Workers start with SIGINT blocked (the mask survives fork and exec), so a Ctrl-C
        # while one starts up reaches it only once it ignores SIGINT; here it waits until the
        # workers are started.
        masked = hasattr(signal, "pthread_sigmask")
        previous_mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT}) if masked else None
        try:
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
        finally:
            if masked:
                signal.pthread_sigmask(signal.SIG_SETMASK, previous_mask)
        self._ready = [False] * workers
        # Per worker, the requests sent and not yet answered (a reply abandoned by a stop
        # counts until it is discarded); close() kills a worker with any instead of waiting.
        self._outstanding = [0] * workers
        self._closing = False
        self._lock = threading.Lock()  # one batch at a time: the pipes carry one conversation
        self._tokens = itertools.count()
        # id(object) -> (weak or strong reference, token); a live reference keeps ids unique.
        self._model_tokens: dict[int, tuple[weakref.ref, int]] = {}
        self._problem_tokens: collections.OrderedDict[int, tuple[Any, int]] = collections.OrderedDict()
        self._sent: list[collections.OrderedDict[int, None]] = [
            collections.OrderedDict() for _ in range(workers)
        ]
        self._finalizer = weakref.finalize(
            self, RolloutPool._shutdown, self._connections, self._processes, self._outstanding
        )

    @property
    def workers(self) -> int:
        """The number of worker processes."""
        return len(self._processes)

    def __enter__(self) -> RolloutPool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Stops the workers (idempotent); one still scoring a request is killed, not waited for."""
        if self._finalizer.alive:
            self._closing = True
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

    def costs(
        self,
        model: torch.nn.Module,
        problem,
        normalised: torch.Tensor,
        *,
        stop: Callable[[], bool] | None = None,
    ) -> torch.Tensor:
        """:func:`models.planning.costs.candidate_costs` of ``normalised`` (B, D), split between
        the workers; (B,) costs, bit-identical to scoring in this process.

        ``stop``: checked every :data:`STOP_POLL_S` while the workers score.

        Raises:
            RolloutPoolStopped: ``stop`` said stop (the pool stays open).
            RolloutPoolError: The pool is closed, the model cannot be sent to a process
                (a ``torch.compile``d one), or a worker failed; the last closes the pool.
        """
        with self._lock:
            return self._costs(model, problem, normalised, stop)

    def _costs(self, model: torch.nn.Module, problem, normalised: torch.Tensor, stop=None) -> torch.Tensor:
        return torch.cat(self._scatter("costs", model, problem, normalised, stop=stop))

    def _scatter(
        self,
        kind: str,
        model,
        problem,
        rows: torch.Tensor,
        *arguments,
        extra_s: float = 0.0,
        stop=None,
        group_rows: int = 1,
    ) -> list:
        """Sends each worker a contiguous share of ``rows`` as a ``kind`` request (with the
        model and the problem first where it lacks them) and gathers the replies in order.
        ``group_rows``: consecutive groups of that many rows (the last may be shorter) stay
        whole, shared out between the workers. Call with the lock held."""
        self._check_open()
        model_token = self._token_of_model(model)
        problem_token = self._token_of_problem(problem)
        groups = -(-len(rows) // group_rows)
        shares = [
            rows.detach()[int(part[0]) * group_rows : (int(part[-1]) + 1) * group_rows]
            for part in torch.tensor_split(torch.arange(groups), self.workers)
            if len(part)
        ]
        payloads: dict[str, bytes] = {}
        for index, share in enumerate(shares):
            self._ensure_sent(index, model, model_token, problem, problem_token, payloads)
            self._request(index, (kind, model_token, problem_token, share, *arguments))
        return [self._expect(index, kind, extra_s, stop) for index in range(len(shares))]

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
        *,
        stop: Callable[[], bool] | None = None,
    ) -> Descent:
        """:func:`models.planning.optimisers.descend_in_groups` (``step_rule``, ``trials``) on
        :func:`models.planning.costs.candidate_costs` from ``starts`` (S, D), the descent's
        groups (:data:`~models.planning.optimisers.DESCENT_GROUP`) split between the workers,
        each share descended in its worker (its gradients and points scored there too); the
        same steps as in this process, bit for bit. Where a worker ran out of time first,
        every share is cut to the steps all took.

        Raises:
            RolloutPoolError: As :meth:`costs` (``stop`` too).
        """
        with self._lock:
            # A worker starts no step after time_left_s, and one step is like one batch.
            replies = self._scatter(
                "descend", model, problem, starts, steps, learning_rate, time_left_s, step_rule, trials,
                extra_s=time_left_s, stop=stop, group_rows=DESCENT_GROUP,
            )  # fmt: skip
        return joined_descents(replies)

    def predict(
        self,
        model: torch.nn.Module,
        problem,
        physical: dict[str, float],
        *,
        stop: Callable[[], bool] | None = None,
    ) -> torch.Tensor:
        """:func:`models.planning.costs.predict` of one physical parameter vector, in the first
        worker (which holds the plan's shared prefix); (M, P, 3), bit-identical.

        Raises:
            RolloutPoolError: As :meth:`costs` (``stop`` too).
        """
        with self._lock:
            self._check_open()
            model_token = self._token_of_model(model)
            problem_token = self._token_of_problem(problem)
            self._ensure_sent(0, model, model_token, problem, problem_token, {})
            self._request(0, ("predict", model_token, problem_token, dict(physical)))
            return self._expect(0, "predict", stop=stop)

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

    def _request(self, index: int, message) -> None:
        """Sends a message that the worker answers."""
        self._send(index, message)
        self._outstanding[index] += 1

    def _discard_abandoned(self, index: int) -> None:
        """Reads and drops the replies a stop left unread, so the pipe is in step again."""
        while self._outstanding[index]:
            self._expect(index, None)

    def _send(self, index: int, message) -> None:
        # Requests are never pipelined, so a reply still due was abandoned by a stop: read it
        # first (a worker blocked writing a large reply would not read this message).
        self._discard_abandoned(index)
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

    def _expect(self, index: int, kind: str | None, extra_s: float = 0.0, stop=None):
        """The payload of worker ``index``'s next reply, which must be ``kind`` (None: any, to
        discard); any other reply (an error), an exit or silence closes the pool: the pipes
        are out of step. ``extra_s``: seconds the reply may take beyond ``reply_timeout_s``
        (a descent's). ``stop``: checked every :data:`STOP_POLL_S`; when it says stop, the
        reply is left for :meth:`_discard_abandoned` and :class:`RolloutPoolStopped` raised."""
        connection = self._connections[index]
        timeout_s = self.reply_timeout_s + max(0.0, extra_s)
        deadline = time.monotonic() + timeout_s
        try:
            while not connection.poll(min(STOP_POLL_S, max(0.0, deadline - time.monotonic()))):
                if self._closing:
                    self._fail(index, "")
                if stop is not None and stop():
                    raise RolloutPoolStopped(f"stopped while rollout worker {index} was scoring")
                if time.monotonic() >= deadline:
                    self._fail(index, f"did not answer within {timeout_s:g} s")
            reply_kind, payload = connection.recv()
        except (EOFError, OSError):
            self._processes[index].join(timeout=1.0)
            self._fail(index, f"exited (exit code {self._processes[index].exitcode})")
        if kind != "ready":  # the one message a worker sends unasked
            self._outstanding[index] -= 1
        if kind is None:
            return payload
        if reply_kind == "error":
            self._fail(index, f"failed: {payload}")
        if reply_kind != kind:
            self._fail(index, f"answered {reply_kind!r} where {kind!r} was due")
        return payload

    def _fail(self, index: int, why: str):
        if self._closing:  # the owner closed the pool: no worker failed
            raise RolloutPoolError(f"the rollout pool was closed while rollout worker {index} was busy")
        self.broken = f"rollout worker {index} {why}"
        self.close()
        raise RolloutPoolError(self.broken)

    @staticmethod
    def _shutdown(connections, processes, outstanding) -> None:
        for index, connection in enumerate(connections):
            if outstanding[index] and processes[index].is_alive():
                processes[index].kill()  # busy with a batch nobody will read: do not wait
                continue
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
