"""The local objective as named, weighted critics (as Nav2's DWB and MPPI critics).

Each critic scores every candidate rollout (higher is better, dimensionless, roughly in [-1, 1]);
the objective is the weighted sum, and inadmissible candidates (eq 10) score -inf. The per-critic
weighted scores of the chosen command go to the diagnostics, so a decision can be explained term
by term. The paper's objective is `paper_critics(dwa)`, built from `DWAParams`' weights.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from robotd.description import RobotParams

from . import path as pathlib
from .dynamic_window import RolloutEvaluation
from .kinematics import wrap_angle
from .obstacles import FloatArray
from .params import DWAParams

PATH_DISTANCE_SCALE = 0.5  # m: a rollout this far from the path on average scores -1
NEAR_FUTURE_DECAY = 0.8  # s: the path distance is weighted by exp(-t / this) along the rollout
GOAL_APPROACH_DECEL = 0.5  # share of the braking limit used to slow down for the goal: v_des = sqrt(2 (share b) d)


@dataclass
class CriticContext:
    """What every critic sees: the rollouts, the path target, the last command, the robot."""

    ev: RolloutEvaluation
    path_index: pathlib.PathIndex
    s_robot: float  # the robot's progress along the global path [m]
    goal_distance: float  # [m]
    prev: tuple[float, float]  # last commanded (v [m/s], ω [rad/s])
    robot: RobotParams
    dwa: DWAParams
    _cache: dict = field(default_factory=dict)

    @cached_property
    def controls(self) -> FloatArray:
        u = self.ev.controls
        return u if u.ndim == 2 else u[:, 0, :]

    @cached_property
    def projection(self) -> pathlib.Projection:
        """Every rollout pose projected onto the path piece (computed once, shared)."""
        return self.path_index.project(self.ev.poses[..., :2])


@dataclass(frozen=True)
class Critic:
    """name; weight; score: context -> (C,) unweighted scores (higher is better)."""

    name: str
    weight: float
    score: Callable[[CriticContext], FloatArray]


def path_distance(ctx: CriticContext) -> FloatArray:
    """Minus the mean distance to the path, weighted towards the near future, per PATH_DISTANCE_SCALE."""
    decay = np.exp(-ctx.ev.times / NEAR_FUTURE_DECAY)
    return -(ctx.projection.distance * decay).sum(axis=1) / decay.sum() / PATH_DISTANCE_SCALE


def progress(ctx: CriticContext) -> FloatArray:
    """Progress along the path at the rollout's end, per the distance top speed covers in the horizon."""
    return (ctx.projection.s[:, -1] - ctx.s_robot) / (ctx.robot.v_max * ctx.dwa.horizon)


def heading(ctx: CriticContext) -> FloatArray:
    """Minus the heading error to the path tangent at the rollout's end, per π."""
    return -np.abs(wrap_angle(ctx.ev.poses[:, -1, 2] - ctx.projection.heading[:, -1])) / math.pi


def clearance(ctx: CriticContext) -> FloatArray:
    """Minimum pseudo distance (capped, per the cap); a rollout that collides if held scores minus
    the share of the horizon left at the collision."""
    c = np.minimum(np.maximum(ctx.ev.clearance, 0.0), ctx.dwa.clearance_cap) / ctx.dwa.clearance_cap
    colliding = np.isfinite(ctx.ev.t_collision)
    return np.where(colliding, -(1.0 - ctx.ev.t_collision / ctx.dwa.horizon), c)


def speed(ctx: CriticContext) -> FloatArray:
    """Closeness to the speed that can still stop at the goal, v_des = sqrt(2 share b d)."""
    r = ctx.robot
    v_des = min(r.v_max, math.sqrt(2.0 * GOAL_APPROACH_DECEL * r.decel_max * max(ctx.goal_distance, 0.0)))
    return 1.0 - np.abs(ctx.controls[:, 0] - v_des) / r.v_max


def smoothness(ctx: CriticContext) -> FloatArray:
    """Minus the change of command from the last one (each axis per its limit)."""
    v, w = ctx.controls[:, 0], ctx.controls[:, 1]
    return -(np.abs(v - ctx.prev[0]) / ctx.robot.v_max + np.abs(w - ctx.prev[1]) / ctx.robot.omega_max)


def paper_critics(dwa: DWAParams) -> tuple[Critic, ...]:
    """The paper's local objective with the configured weights."""
    return (
        Critic("path_distance", dwa.w_path, path_distance),
        Critic("progress", dwa.w_progress, progress),
        Critic("heading", dwa.w_heading, heading),
        Critic("clearance", dwa.w_clearance, clearance),
        Critic("speed", dwa.w_speed, speed),
        Critic("smoothness", dwa.w_smooth, smoothness),
    )


def evaluate(critics: Sequence[Critic], ctx: CriticContext) -> tuple[FloatArray, dict[str, FloatArray]]:
    """(C,) total score (-inf where inadmissible) and each critic's weighted (C,) scores."""
    parts = {c.name: c.weight * c.score(ctx) for c in critics if c.weight != 0.0}
    total = np.sum(list(parts.values()), axis=0) if parts else np.zeros(len(ctx.ev.admissible))
    return np.where(ctx.ev.admissible, total, -np.inf), parts
