"""What goes into and comes out of the controller's step.

Frames: pose and obstacles in one fixed frame (the map frame of REP-105; the daemon uses odom
as map). Wheel speeds are rim speeds in m/s, [left, right], positive driving the robot forward.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .obstacles import FloatArray, ObstacleSet


@dataclass(frozen=True)
class Goal:
    """A goal position [m] in the map frame, an optional final yaw [rad] and a tolerance [m]."""

    x: float
    y: float
    yaw: float | None = None
    tolerance: float = 0.3

    def __post_init__(self) -> None:
        vals = [self.x, self.y, self.tolerance] + ([] if self.yaw is None else [self.yaw])
        if not all(math.isfinite(v) for v in vals):
            raise ValueError(f"goal has a non-finite value: {self}")
        if self.tolerance <= 0:
            raise ValueError(f"goal tolerance must be > 0, got {self.tolerance}")

    @property
    def xy(self) -> FloatArray:
        return np.array([self.x, self.y])


@dataclass(frozen=True)
class Observation:
    """One control cycle's input.

    t: time [s] on any monotonic clock; pose: (3,) x [m], y [m], yaw [rad];
    wheel_speeds: (2,) measured [left, right] rim speeds [m/s]; obstacles: true-size (not inflated)
    obstacles at time t; goal: None means hold still.
    """

    t: float
    pose: FloatArray
    wheel_speeds: FloatArray
    obstacles: ObstacleSet
    goal: Goal | None


@dataclass
class Diagnostics:
    """What the step decided and why; published as telemetry."""

    min_pseudo_distance: float = math.inf
    dwa_candidates: int = 0
    dwa_admissible: int = 0
    best_score: float = math.nan
    qp_status: str = "not run"
    qp_ms: float = 0.0
    xi: float = 0.0
    reason: str = ""
    step_ms: float = 0.0
    replanned: bool = False
    replan_ms: float = 0.0
    inline_plan_ms: float = 0.0  # wall time of a global plan computed inside this step (inline runner) [ms]
    adopted_plan: bool = False  # this step adopted a new global plan (inline or from the worker)
    global_path: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    local_trajectory: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    reference: tuple[float, float] = (0.0, 0.0)
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready view (arrays become nested lists, non-finite floats become None)."""

        def clean(v: Any) -> Any:
            if isinstance(v, np.ndarray):
                return np.round(v, 4).tolist()
            if isinstance(v, float):
                return v if math.isfinite(v) else None
            if isinstance(v, tuple):
                return [clean(x) for x in v]
            if isinstance(v, dict):
                return {k: clean(x) for k, x in v.items()}
            return v

        return {k: clean(v) for k, v in self.__dict__.items()}


@dataclass
class Command:
    """The step's output: wheel speeds to send, the body twist they mean, and the status.

    status: "idle" (no goal), "navigating", "goal_reached", "braking" (safety stop, see
    diagnostics.reason), "unreachable" (no collision-free path found; robot held still).
    """

    wheel_speeds: FloatArray
    v: float
    omega: float
    status: str
    diagnostics: Diagnostics
