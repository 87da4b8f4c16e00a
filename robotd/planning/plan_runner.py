"""Where the global planner runs: inline (simulation, deterministic in simulated time), on a
worker thread, or in a worker process (the daemon: the control loop never waits for a plan).

Both run the same `GlobalPlanner.plan`; the controller submits requests and polls for results.
"""

from __future__ import annotations

import concurrent.futures
import concurrent.futures.process
import contextlib
import multiprocessing
import os
import threading
import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from .global_planner import Bounds, GlobalPlan, GlobalPlanner
from .obstacles import FloatArray, ObstacleSet


@dataclass(frozen=True)
class PlanRequest:
    start: FloatArray
    goal: FloatArray
    obstacles: ObstacleSet
    bounds: Bounds
    seed: int
    warm_start: GlobalPlan | None
    goal_id: int
    start_heading: float | None = None
    reason: str = ""
    runs: int = 1


@dataclass(frozen=True)
class PlanResult:
    request: PlanRequest
    plan: GlobalPlan


class PlanRunner(Protocol):
    def submit(self, planner: GlobalPlanner, request: PlanRequest) -> bool:
        """Start planning; False if a plan is already running (the request is dropped)."""
        ...

    def poll(self) -> PlanResult | None:
        """The finished result, once; None if nothing finished since the last poll."""
        ...

    @property
    def busy(self) -> bool: ...

    def close(self) -> None: ...


def _run(planner: GlobalPlanner, request: PlanRequest) -> PlanResult:
    plan = planner.plan(
        request.start,
        request.goal,
        request.obstacles,
        request.bounds,
        np.random.default_rng(request.seed),
        warm_start=request.warm_start,
        start_heading=request.start_heading,
        runs=request.runs,
    )
    return PlanResult(request, plan)


class InlineRunner:
    """Plans synchronously inside `submit`."""

    def __init__(self) -> None:
        self._result: PlanResult | None = None

    def submit(self, planner: GlobalPlanner, request: PlanRequest) -> bool:
        self._result = _run(planner, request)
        return True

    def poll(self) -> PlanResult | None:
        result, self._result = self._result, None
        return result

    @property
    def busy(self) -> bool:
        return False

    def close(self) -> None:
        pass


class _PoolRunner:
    """One plan at a time on a one-worker executor; `_new_pool` makes the executor."""

    def __init__(self) -> None:
        self._pool = self._new_pool()
        self._future: concurrent.futures.Future[PlanResult] | None = None
        self._lock = threading.Lock()

    def _new_pool(self) -> concurrent.futures.Executor:
        raise NotImplementedError

    def submit(self, planner: GlobalPlanner, request: PlanRequest) -> bool:
        with self._lock:
            if self._future is not None and not self._future.done():
                return False
            self._future = self._pool.submit(_run, planner, request)
            return True

    def poll(self) -> PlanResult | None:
        """The finished result, once; re-raises what the plan raised (a dead worker process
        included: the next submit gets a fresh one)."""
        with self._lock:
            fut = self._future
            if fut is None or not fut.done():
                return None
            self._future = None
        try:
            return fut.result()
        except concurrent.futures.process.BrokenProcessPool:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = self._new_pool()
            raise

    @property
    def busy(self) -> bool:
        fut = self._future
        return fut is not None and not fut.done()

    def close(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)


class ThreadRunner(_PoolRunner):
    """Plans on one worker thread (numpy releases the GIL in its heavy loops, but the control
    loop still waits for the GIL while a plan runs Python code)."""

    def _new_pool(self) -> concurrent.futures.Executor:
        return concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="global-planner")


def _lower_priority(niceness: int) -> None:
    with contextlib.suppress(OSError):
        os.nice(niceness)


class ProcessRunner(_PoolRunner):
    """Plans in one worker process (spawned, so no threads of the daemon are forked), at
    `niceness` below the daemon: the control loop never contends with a plan for the GIL, and
    the OS gives the loop the CPU first. The worker starts (imports) at construction."""

    def __init__(self, niceness: int = 5) -> None:
        self.niceness = niceness
        super().__init__()

    def _new_pool(self) -> concurrent.futures.Executor:
        pool = concurrent.futures.ProcessPoolExecutor(
            max_workers=1,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_lower_priority,
            initargs=(self.niceness,),
        )
        pool.submit(os.getpid)  # start the worker now, not at the first plan
        return pool

    def close(self) -> None:
        """Stop now: a plan in progress is abandoned (its process terminated, killed after 3 s);
        returns once the worker is gone."""
        processes = list(getattr(self._pool, "_processes", {}).values())  # no public API before 3.14
        super().close()
        for process in processes:
            with contextlib.suppress(Exception):
                process.terminate()
        for process in processes:
            _await_exit(process)


def _await_exit(process: multiprocessing.process.BaseProcess, timeout: float = 3.0) -> None:
    """Wait until `process` is gone, killing it if SIGTERM has not ended it within `timeout` s."""
    if not _gone_within(process, timeout):
        with contextlib.suppress(Exception):
            process.kill()
        _gone_within(process, timeout)


def _gone_within(process: multiprocessing.process.BaseProcess, timeout: float) -> bool:
    """Polls `is_alive` rather than trusting one `join`: the executor's manager thread may reap
    the worker concurrently, and a join that loses that race reports the process alive."""
    deadline = time.monotonic() + timeout
    while process.is_alive() and time.monotonic() < deadline:
        process.join(0.05)
    return not process.is_alive()
