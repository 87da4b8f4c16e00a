"""Differential-drive kinematics (paper section 2, eqs 1-7), vectorised.

Conventions: REP-103 (x forward, y left, yaw counter-clockwise). Wheel speeds are rim speeds
[m/s], [left, right]; d is half the track width [m].

    v = (v_R + v_L) / 2,   ω = (v_R - v_L) / (2 d)                       (eq 6 and the line before)

The paper's eq 7 has typos (θ(1 + ω) instead of θ + ωΔt and a sign slip). The exact arc for a
constant (v, ω) held for Δt is

    x' = x + (v/ω) (sin(θ + ωΔt) - sin θ)
    y' = y - (v/ω) (cos(θ + ωΔt) - cos θ)
    θ' = θ + ωΔt

with the straight-line limit x' = x + vΔt cos θ, y' = y + vΔt sin θ as ω -> 0.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .obstacles import FloatArray

# Below this |ω Δt| the arc formulas lose precision; use the second-order series instead.
_SMALL_TURN = 1e-6


def wheels_to_twist(wheel_speeds: ArrayLike, half_track: float) -> tuple[FloatArray, FloatArray]:
    """(..., 2) [v_L, v_R] -> (v, ω) each (...)."""
    w = np.asarray(wheel_speeds, dtype=float)
    return 0.5 * (w[..., 1] + w[..., 0]), (w[..., 1] - w[..., 0]) / (2.0 * half_track)


def twist_to_wheels(v: ArrayLike, omega: ArrayLike, half_track: float) -> FloatArray:
    """(v, ω) -> (..., 2) [v_L, v_R]."""
    v = np.asarray(v, dtype=float)
    om = np.asarray(omega, dtype=float)
    return np.stack([v - om * half_track, v + om * half_track], axis=-1)


def wheel_to_twist_matrix(half_track: float) -> FloatArray:
    """M with (v, ω) = M @ (v_L, v_R): the 2x2 wheel Jacobian of the paper (invertible)."""
    return np.array([[0.5, 0.5], [-0.5 / half_track, 0.5 / half_track]])


def integrate_arc(pose: ArrayLike, v: ArrayLike, omega: ArrayLike, dt: ArrayLike) -> FloatArray:
    """Exact pose after holding (v, ω) for dt. pose (..., 3); v, omega, dt broadcast. Returns (..., 3)."""
    p = np.asarray(pose, dtype=float)
    v = np.asarray(v, dtype=float)
    om = np.asarray(omega, dtype=float)
    dt = np.asarray(dt, dtype=float)
    th = p[..., 2]
    dth = om * dt
    a, b = _chord_factors(dth)
    s = v * dt
    cos, sin = np.cos(th), np.sin(th)
    # rotate the chord (s a, s b) expressed in the start heading frame into the world
    dx = s * (a * cos - b * sin)
    dy = s * (a * sin + b * cos)
    return np.stack(np.broadcast_arrays(p[..., 0] + dx, p[..., 1] + dy, wrap_angle(th + dth)), axis=-1)


def rollout(pose: ArrayLike, controls: ArrayLike, dt: float, steps: int, hold: int | None = None) -> FloatArray:
    """Poses of many candidate controls, all at once.

    pose: (3,) start. controls: (C, S, 2) sequences of (v, ω), each held for `hold` steps
    (default: steps // S, the last one to the end), or (C, 2) for a single held command.
    Returns (C, steps, 3): the pose after each step of dt [s] (the start pose is not included).
    """
    pose = np.asarray(pose, dtype=float)
    u = np.asarray(controls, dtype=float)
    if u.ndim == 2:
        u = u[:, None, :]
    c, s, _ = u.shape
    th0 = float(pose[2])
    if s == 1:  # one held command per row: the turn and the chord are the same every step
        dth = u[:, :, 1] * dt  # (C, 1)
        a, b = _chord_factors(dth)
        th_start = th0 + dth * np.arange(steps)
        sa, sb = u[:, :, 0] * dt * a, u[:, :, 0] * dt * b
    else:
        hold = max(1, steps // s) if hold is None else hold
        idx = np.minimum(np.arange(steps) // hold, s - 1)
        dth = u[:, idx, 1] * dt  # (C, steps)
        # heading at the start of each step, then exact chords: closed form without a Python loop
        th_start = np.empty_like(dth)
        th_start[:, 0] = th0
        np.cumsum(dth[:, :-1], axis=1, out=th_start[:, 1:])
        th_start[:, 1:] += th0
        a, b = _chord_factors(dth)
        sdist = u[:, idx, 0] * dt
        sa, sb = sdist * a, sdist * b
    cos, sin = np.cos(th_start), np.sin(th_start)
    out = np.empty((c, steps, 3))
    np.cumsum(sa * cos - sb * sin, axis=1, out=out[..., 0])
    np.cumsum(sa * sin + sb * cos, axis=1, out=out[..., 1])
    out[..., 0] += pose[0]
    out[..., 1] += pose[1]
    out[..., 2] = wrap_angle(th_start + dth)
    return out


def _chord_factors(dth: FloatArray) -> tuple[FloatArray, FloatArray]:
    """sin(dθ)/dθ and (1 - cos dθ)/dθ: the chord of an arc turning by dθ, per metre travelled, in
    the start heading's frame; their series near dθ = 0, where the quotients lose precision."""
    small = np.abs(dth) < _SMALL_TURN
    safe = np.where(small, 1.0, dth)
    a = np.where(small, 1.0 - dth**2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, dth / 2.0, (1.0 - np.cos(safe)) / safe)
    return a, b


def body_points(poses: ArrayLike, offsets: ArrayLike) -> FloatArray:
    """Centres of the body's covering circles: poses (..., 3), offsets (B,) along x -> (..., B, 2)."""
    p = np.asarray(poses, dtype=float)
    o = np.asarray(offsets, dtype=float)
    out = np.empty((*p.shape[:-1], o.shape[0], 2))
    np.multiply(np.cos(p[..., 2])[..., None], o, out=out[..., 0])
    np.multiply(np.sin(p[..., 2])[..., None], o, out=out[..., 1])
    out[..., 0] += p[..., 0, None]
    out[..., 1] += p[..., 1, None]
    return out


def wrap_angle(a: ArrayLike) -> FloatArray:
    """Angle(s) wrapped to [-π, π)."""
    return (np.asarray(a, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi
