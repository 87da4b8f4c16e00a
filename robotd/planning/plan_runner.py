"""Where the global planner runs: inline (simulation, deterministic in simulated time) or on a
worker thread (the daemon: the control loop never waits for a plan).

Both run the same `GlobalPlanner.plan`; the controller submits requests and polls for results.
"""

from __future__ import annotations

import concurrent.futures
import threading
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


class ThreadRunner:
    """Plans on one worker thread; numpy releases the GIL in its heavy loops."""

    def __init__(self) -> None:
        self._pool = concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="global-planner")
        self._future: concurrent.futures.Future[PlanResult] | None = None
        self._lock = threading.Lock()

    def submit(self, planner: GlobalPlanner, request: PlanRequest) -> bool:
        with self._lock:
            if self._future is not None and not self._future.done():
                return False
            self._future = self._pool.submit(_run, planner, request)
            return True

    def poll(self) -> PlanResult | None:
        with self._lock:
            fut = self._future
            if fut is None or not fut.done():
                return None
            self._future = None
        return fut.result()

    @property
    def busy(self) -> bool:
        fut = self._future
        return fut is not None and not fut.done()

    def close(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)
