"""The dynamic window (paper section 3, eqs 8-10) and the evaluation of candidate rollouts.

V = Vs ∩ Vd ∩ Va:
- Vs (eq 8): v in [v_min, v_max], ω in [-ω_max, ω_max], and both wheels within their speed limit;
- Vd (eq 9): what the accelerations reach in one window Δt from the current (v_c, ω_c);
- Va (eq 10): v <= sqrt(2 dist(v, ω) v̇_b) and |ω| <= sqrt(2 θdist(v, ω) ω̇_b): the robot can still
  stop before the first obstacle on the arc. Checked exactly, and for moving obstacles too, by
  rolling out the braking manoeuvre itself (hold the command one window, then brake at v̇_b and ω̇_b)
  for every candidate whose held rollout collides; the stopped robot must stay clear for the rest
  of the horizon, so stopping in the path of a moving obstacle is not admissible.

Collision of a rollout is judged by the minimum pseudo distance H (eq 13) of the body's covering
circles to the obstacles inflated by the circle radius and the safety margin; moving obstacles are
evaluated at their predicted position at each rollout time. A robot that already stands inside the
inflated margin (H0 < 0) is not trapped: only going deeper than H0 counts as a collision.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from robotd.description import RobotParams

from .kinematics import body_points, rollout
from .obstacles import FloatArray, ObstacleSet, min_pseudo_distance
from .params import DWAParams

_INSIDE_TOL = 1e-4  # pseudo distance D; a wall's D (exponent 10) changes ~20 per metre at its margin


@dataclass(frozen=True)
class Window:
    """The box Vs ∩ Vd of (v [m/s], ω [rad/s])."""

    v_lo: float
    v_hi: float
    w_lo: float
    w_hi: float

    @property
    def lower(self) -> FloatArray:
        return np.array([self.v_lo, self.w_lo])

    @property
    def upper(self) -> FloatArray:
        return np.array([self.v_hi, self.w_hi])

    def contains(self, v: ArrayLike, omega: ArrayLike, tol: float = 1e-9) -> np.ndarray:
        v = np.asarray(v)
        omega = np.asarray(omega)
        return (
            (v >= self.v_lo - tol) & (v <= self.v_hi + tol) & (omega >= self.w_lo - tol) & (omega <= self.w_hi + tol)
        )


def dynamic_window(v_c: float, omega_c: float, robot: RobotParams, window_time: float) -> Window:
    """Vs ∩ Vd around the current twist. If the current twist lies outside Vs (e.g. after a
    disturbance), the window is the part of Vs nearest to what the accelerations reach."""
    v_lo = max(robot.v_min, v_c - robot.decel_max * window_time)
    v_hi = min(robot.v_max, v_c + robot.accel_max * window_time)
    w_lo = max(-robot.omega_max, omega_c - robot.alpha_max * window_time)
    w_hi = min(robot.omega_max, omega_c + robot.alpha_max * window_time)
    if v_lo > v_hi:  # outside Vs: take the reachable edge
        v_lo = v_hi = float(np.clip(v_c, robot.v_min, robot.v_max))
    if w_lo > w_hi:
        w_lo = w_hi = float(np.clip(omega_c, -robot.omega_max, robot.omega_max))
    return Window(v_lo, v_hi, w_lo, w_hi)


def _axis(lo: float, hi: float, step: float, centre: float) -> FloatArray:
    """Grid points at `step` through the window that include both edges and `centre` if inside."""
    pts = np.arange(lo, hi, step)
    extra = [hi] + ([centre] if lo < centre < hi else [])
    return np.unique(np.round(np.concatenate([pts, extra]), 9))


def sample_window(window: Window, robot: RobotParams, dwa: DWAParams, v_c: float = 0.0, omega_c: float = 0.0) -> FloatArray:
    """(C, 2) candidates (v, ω) on the paper's grid (0.1 m/s x 0.05 rad/s by default) inside the
    window and inside the wheel-speed limit |v| + d|ω| <= wheel_speed_max."""
    vs = _axis(window.v_lo, window.v_hi, dwa.v_resolution, v_c)
    ws = _axis(window.w_lo, window.w_hi, dwa.omega_resolution, omega_c)
    if window.w_lo < 0.0 < window.w_hi:
        ws = np.unique(np.append(ws, 0.0))  # driving straight is always a candidate
    grid = np.stack(np.meshgrid(vs, ws, indexing="ij"), axis=-1).reshape(-1, 2)
    return grid[within_wheel_limits(grid[:, 0], grid[:, 1], robot)]


def within_wheel_limits(v: ArrayLike, omega: ArrayLike, robot: RobotParams, tol: float = 1e-9) -> np.ndarray:
    return np.abs(np.asarray(v)) + robot.half_track * np.abs(np.asarray(omega)) <= robot.wheel_speed_max + tol


@dataclass
class RolloutEvaluation:
    """Rollouts of C candidate controls over T steps.

    poses (C, T, 3); times (T,) [s]; h (C, T) minimum pseudo distance of the body at each step;
    t_collision (C,) first time the rollout collides [s] (inf if never within the horizon);
    admissible (C,) the Va test (eq 10); clearance (C,) min H before the collision (or over the horizon);
    t_escape (C,) the later of t_collision and the first collision of the candidate's braking
    manoeuvre, the stopped robot's until stop_horizon included [s] (inf: one of them never collides;
    without the braking check, t_collision): what an evasion among inadmissible candidates maximises.
    """

    controls: FloatArray
    poses: FloatArray
    times: FloatArray
    h: FloatArray
    h0: float
    t_collision: FloatArray
    admissible: np.ndarray
    clearance: FloatArray
    t_escape: FloatArray


def evaluate_rollouts(
    pose: ArrayLike,
    controls: ArrayLike,
    obstacles: ObstacleSet,
    robot: RobotParams,
    dwa: DWAParams,
    brake_check: bool = True,
    h0: float | None = None,
) -> RolloutEvaluation:
    """Roll out controls ((C, 2) or (C, S, 2) sequences of (v, ω)) from pose and judge them.

    obstacles: already inflated by the robot's circle radius + safety margin, velocities in m/s.
    brake_check: False skips eq 10's braking rollouts: a candidate whose held rollout collides is
    then inadmissible (stricter, cheaper; the local refinement uses it).
    h0: the body's H at pose, if the caller already has it (repeated evaluations from one pose).
    """
    pose = np.asarray(pose, dtype=float)
    u = np.asarray(controls, dtype=float)
    u3 = u[:, None, :] if u.ndim == 2 else u
    steps = max(1, round(dwa.horizon / dwa.rollout_dt))
    poses = rollout(pose, u3, dwa.rollout_dt, steps)
    times = dwa.rollout_dt * np.arange(1, steps + 1, dtype=np.float64)
    offsets = np.asarray(robot.circle_offsets)
    if len(obstacles) == 0:
        h = np.full((u3.shape[0], steps), np.inf)
        h0 = np.inf
    else:
        h = _body_h(poses, offsets, obstacles, times)
        if h0 is None:
            h0 = body_h0(pose, obstacles, robot)
    # inside a margin already: deeper by more than _INSIDE_TOL (a few µm for a wall or a disc) is a
    # collision; less is rounding, e.g. of a rollout along a wall the robot is inside the margin of
    floor = min(0.0, h0 - _INSIDE_TOL) - 1e-9
    first = _first_hit(h, floor)
    t_col = np.where(first < steps, times[np.minimum(first, steps - 1)], np.inf)
    # Va (eq 10), generalised to moving obstacles: a candidate whose held rollout collides is still
    # admissible if holding it for one window and then braking at the limits stays clear.
    admissible = first == steps
    t_escape = t_col.copy()
    hits = np.flatnonzero(~admissible)
    if len(hits) and brake_check:
        brake_poses = rollout(pose, braking_profile(u3[hits, 0, :], robot, dwa, steps), dwa.rollout_dt, steps, hold=1)
        first_brake = _first_hit(_body_h(brake_poses, offsets, obstacles, times), floor)
        t_brake = np.where(first_brake < steps, times[np.minimum(first_brake, steps - 1)],
                           _stopped_hit_time(brake_poses[:, -1], offsets, obstacles, dwa, floor))
        admissible[hits] = ~np.isfinite(t_brake)
        t_escape[hits] = np.maximum(t_col[hits], t_brake)
    # clearance: min H over the steps before the first collision
    masked = np.where(np.arange(steps)[None, :] < first[:, None], h, np.inf)
    clearance = np.where(first > 0, masked.min(axis=1), h[:, 0])
    return RolloutEvaluation(u, poses, times, h, h0, t_col, admissible, clearance, t_escape)


def body_h0(pose: ArrayLike, obstacles: ObstacleSet, robot: RobotParams) -> float:
    """The body's minimum pseudo distance H at pose (+inf with no obstacles)."""
    if len(obstacles) == 0:
        return np.inf
    offsets = np.asarray(robot.circle_offsets)
    return float(min_pseudo_distance(body_points(np.asarray(pose, dtype=float), offsets), obstacles).min())


def braking_profile(u0: FloatArray, robot: RobotParams, dwa: DWAParams, steps: int) -> FloatArray:
    """(C, steps, 2): each (v, ω) held for one window, then braked to zero at the limits."""
    t_mid = dwa.rollout_dt * (np.arange(steps) + 0.5)
    late = np.maximum(t_mid - dwa.window_time, 0.0)
    v = np.sign(u0[:, :1]) * np.maximum(np.abs(u0[:, :1]) - robot.decel_max * late, 0.0)
    w = np.sign(u0[:, 1:]) * np.maximum(np.abs(u0[:, 1:]) - robot.alpha_max * late, 0.0)
    return np.stack([v, w], axis=-1)


def _stopped_hit_time(stopped: FloatArray, offsets: FloatArray, obstacles: ObstacleSet, dwa: DWAParams,
                      floor: float) -> FloatArray:
    """(C,) when a moving obstacle first reaches robots stopped at these poses, from the end of the
    horizon until stop_horizon (a crossing obstacle may arrive after the rollouts end) [s]; inf
    where none does."""
    moving = np.flatnonzero(np.any(obstacles.velocity != 0.0, axis=1))
    if len(moving) == 0 or dwa.stop_horizon <= dwa.horizon:
        return np.full(len(stopped), np.inf)
    times = np.arange(dwa.horizon, dwa.stop_horizon + 1e-9, 0.5)
    pts = body_points(stopped, offsets)  # (C, B, 2)
    h = min_pseudo_distance(pts[:, None], obstacles.subset(moving), times[None, :, None]).min(axis=-1)
    first = _first_hit(h, floor)
    return np.where(first < len(times), times[np.minimum(first, len(times) - 1)], np.inf)


def _body_h(poses: FloatArray, offsets: FloatArray, obstacles: ObstacleSet, times: FloatArray) -> FloatArray:
    """(C, T) minimum pseudo distance of the body circles at each rollout pose and time."""
    return min_pseudo_distance(body_points(poses, offsets), obstacles, times[None, :, None]).min(axis=-1)


def _first_hit(h: FloatArray, floor: float) -> np.ndarray:
    """Index of the first step below floor per row; the row length where there is none."""
    hit = h < floor
    return np.where(hit.any(axis=1), hit.argmax(axis=1), h.shape[1])
