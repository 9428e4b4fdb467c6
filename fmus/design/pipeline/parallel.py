"""The offline design's steps on worker processes, with the same results for any number of workers.

:class:`StepRunner` runs steps, pure functions of picklable arguments, on a pool of worker
processes: at most one step per worker at a time, the most urgent ready step first. When a
step is done its continuation runs in the calling process; it stores the result under its
own key and may add further steps (the tube once W is sampled). Since every step is a pure
function and the continuations combine results by key, in a fixed order, the results do
not depend on the number of workers or on the order in which the steps finish.

Where the design runs in this process instead (:func:`default_workers` is 1): one usable
core; a child process of ``multiprocessing`` (a Dask worker, a pool worker: a daemonic
process cannot have children); or ``RMPCT_DESIGN_WORKERS=1``. The workers are forked from
this process where that is safe, else from a fresh ``forkserver`` process
(:func:`start_method`). If the pool cannot start or breaks, the steps not yet done are run
here. A failing step stops the steps that come after it in :attr:`Step.order` (the
order of the serial design); the steps before it still run, and the failure of the
earliest step is raised, as the serial design would raise it.
"""

from __future__ import annotations

import heapq
import multiprocessing
import os
import threading
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from multiprocessing import forkserver
from typing import Any

from ..compiled_plant import plant_library
from ..sets.lp import solver_has_run

#: At most this many workers by default (the design has few long steps).
MAX_WORKERS = 4
#: What the workers' server imports once, so that no worker imports it again.
WORKER_MODULES = ["fmus.design.pipeline.steps"]


def default_workers() -> int:
    """The number of worker processes for the design: the usable cores, at most :data:`MAX_WORKERS`.

    ``RMPCT_DESIGN_WORKERS`` overrides it; 1 (the design runs in this process) in a child
    process of ``multiprocessing``.
    """
    requested = os.environ.get("RMPCT_DESIGN_WORKERS", "").strip()
    if requested.isdigit():
        return max(1, int(requested))
    if multiprocessing.parent_process() is not None or multiprocessing.current_process().daemon:
        return 1
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return max(1, min(MAX_WORKERS, cores))


def start_method() -> str:
    """How the workers are started: ``"fork"`` where that is safe, else ``"forkserver"``.

    A forked worker is ready at once and has everything imported, but it inherits the
    caller's locks and threads as they are: safe only in a process that runs no other Python
    thread and has not run the LP solver yet (HiGHS's thread pool would be copied half
    alive). That is ``python -m fmus design``. Elsewhere (pytest, notebooks, Dask) the workers
    are forked from a clean server process that imports the design once.
    """
    if "fork" in multiprocessing.get_all_start_methods() and threading.active_count() == 1 and not solver_has_run():
        return "fork"
    return "forkserver"


def _timed(function: Callable[..., Any], args: tuple) -> tuple[Any, float]:
    """``function(*args)`` and the processor seconds it took (what a worker runs)."""
    start = time.process_time()
    return function(*args), time.process_time() - start


@dataclass(order=True)
class Step:
    """One unit of work: ``function(*args)``, then ``then(result)`` in the calling process.

    Attributes
    ----------
    priority : float
        Smaller first among the ready steps.
    sequence : int
        The order of :meth:`StepRunner.add` (ties).
    order : int
        The position of the step's stage in the serial design: a failure stops the later ones.
    stage : str
        The stage's name (progress and timings).
    weight : float
        The step's estimated share of the design's work, in the runner's units.
    function, args, then
        The work and its continuation.
    """

    priority: float
    sequence: int
    order: int = field(compare=False)
    stage: str = field(compare=False)
    weight: float = field(compare=False)
    function: Callable[..., Any] = field(compare=False)
    args: tuple = field(compare=False)
    then: Callable[[Any], None] | None = field(compare=False)


class StepRunner:
    """Runs :class:`Step` s on ``workers`` processes (or here, for 1) and reports the share done.

    Parameters
    ----------
    workers : int
        Worker processes; 1 runs every step in this process.
    progress : callable
        Receives ``(share done, message)``: ``share`` is the finished steps' weight over
        ``planned`` (the weights are estimates of the work, not a clock).
    planned : float
        The expected total weight of all steps.
    """

    def __init__(self, workers: int, progress: Callable[[float, str], None], planned: float) -> None:
        self.workers = max(1, int(workers))
        self.progress = progress
        self.planned = float(planned)
        self.done_weight = 0.0
        #: Processor seconds per stage (summed over its steps, wherever they ran).
        self.seconds: dict[str, float] = {}
        self._ready: list[Step] = []
        self._running: dict[Future, Step] = {}
        self._sequence = 0
        self._failure: tuple[int, BaseException] | None = None
        self._pool: ProcessPoolExecutor | None = None
        self._next_report = 0.1

    def start(self) -> None:
        """Make the pool (see the module docstring); a forkserver starts now, to import while this process works."""
        if self.workers > 1 and self._pool is None:
            plant_library()  # built (or found wanting, with its one warning) here: the workers inherit or reuse it
            try:
                method = start_method()
                context = multiprocessing.get_context(method)
                if method == "forkserver":
                    context.set_forkserver_preload(WORKER_MODULES)
                    forkserver.ensure_running()
                self._pool = ProcessPoolExecutor(self.workers, mp_context=context)
            except (OSError, RuntimeError, ValueError):  # no such start method here: every step runs here
                self._abandon_pool()

    def share(self) -> float:
        """The share of the planned work done so far, in [0, 0.99]."""
        return min(self.done_weight / self.planned, 0.99) if self.planned > 0.0 else 0.0

    def say(self, message: str) -> None:
        """Report ``message`` with the share done."""
        self.progress(self.share(), message)

    def add(self, function: Callable[..., Any], *args: Any, stage: str, order: int, weight: float,
            priority: float = 0.0, then: Callable[[Any], None] | None = None) -> None:
        """Queue ``function(*args)`` (see :class:`Step`) and hand it to a free worker; dropped after a failed stage."""
        if self.failed(order - 1):
            return
        self._sequence += 1
        heapq.heappush(self._ready, Step(priority, self._sequence, order, stage, weight, function, args, then))
        self._dispatch()

    def run_here(self, function: Callable[..., Any], *args: Any, stage: str, order: int, weight: float) -> Any:
        """Run ``function(*args)`` in this process now (what other steps wait for); returns its result.

        A failure is recorded as a step's (:meth:`run` raises it) and gives None; so does a
        step after a failed stage, which is not run.
        """
        if self.failed(order - 1):
            return None
        result, seconds, exc = _attempt(function, args)
        self._account(stage, weight, seconds)
        if exc is not None:
            self._fail(order, exc)
        return result

    def failed(self, order: int) -> bool:
        """Whether a stage at or before ``order`` failed."""
        return self._failure is not None and self._failure[0] <= order

    def run(self) -> None:
        """Run every queued step and what their continuations add; raise the earliest failure.

        Raises
        ------
        Exception
            The exception of the failed step earliest in :attr:`Step.order`.
        """
        try:
            while self._ready or self._running:
                if self._running:
                    self._collect()
                else:
                    step = heapq.heappop(self._ready)
                    if not self.failed(step.order - 1):
                        self._finish(step, *_attempt(step.function, step.args))
        finally:
            if self._pool is not None:
                self._pool.shutdown(wait=True, cancel_futures=True)
                self._pool = None
        if self._failure is not None:
            raise self._failure[1]

    def _dispatch(self) -> None:
        """Hand ready steps to free workers."""
        while self._pool is not None and self._ready and len(self._running) < self.workers:
            step = heapq.heappop(self._ready)
            if self.failed(step.order - 1):
                continue
            try:
                self._running[self._pool.submit(_timed, step.function, step.args)] = step
            except (BrokenProcessPool, RuntimeError, OSError):
                heapq.heappush(self._ready, step)
                self._abandon_pool()

    def _collect(self) -> None:
        """Wait for a worker's step, continue it, and refill the workers."""
        finished, _ = wait(self._running, return_when=FIRST_COMPLETED)
        for future in sorted(finished, key=lambda f: self._running[f].sequence):
            exc = future.exception()
            if isinstance(exc, BrokenProcessPool):  # a worker died: the rest runs here
                self._abandon_pool()
                return
            step = self._running.pop(future)
            self._finish(step, *((None, 0.0) if exc is not None else future.result()), exc)
        self._dispatch()

    def _abandon_pool(self) -> None:
        for step in self._running.values():
            heapq.heappush(self._ready, step)
        self._running.clear()
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
        self._pool, self.workers = None, 1

    def _finish(self, step: Step, result: Any, seconds: float, exc: BaseException | None) -> None:
        self._account(step.stage, step.weight, seconds)
        if exc is not None:
            self._fail(step.order, exc)
        elif step.then is not None and not self.failed(step.order - 1):
            _, _, error = _attempt(step.then, (result,))
            if error is not None:  # a continuation's failure counts as its step's
                self._fail(step.order, error)
        if self.share() >= self._next_report:  # a line per tenth of the work
            self._next_report = (int(self.share() * 10) + 1) / 10
            stages = list(dict.fromkeys(s.stage for s in self._running.values()))
            stages = stages or [s.stage for s in sorted(self._ready)[:1]]
            self.say("working on: " + ", ".join(stages) if stages else "finishing")

    def _account(self, stage: str, weight: float, seconds: float) -> None:
        self.done_weight += weight
        self.seconds[stage] = self.seconds.get(stage, 0.0) + seconds

    def _fail(self, order: int, exc: BaseException) -> None:
        if self._failure is None or order < self._failure[0]:
            self._failure = (order, exc)
        self._ready = [step for step in self._ready if not self.failed(step.order - 1)]
        heapq.heapify(self._ready)


def _attempt(function: Callable[..., Any], args: tuple) -> tuple[Any, float, BaseException | None]:
    """``(result, seconds, None)`` of ``function(*args)``, or ``(None, seconds, exception)`` if it raised."""
    start = time.process_time()
    try:
        result = function(*args)
    except Exception as exc:  # recorded, and raised by StepRunner.run in the serial design's order
        return None, time.process_time() - start, exc
    return result, time.process_time() - start, None
