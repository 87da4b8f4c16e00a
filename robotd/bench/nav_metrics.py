"""Metrics of one closed-loop run, computed from its trajectory (pure numpy, no I/O).

Frames: the world (map) frame; metres, seconds, radians.

Control error (paper eq 23). As printed, e = sqrt(sum_i (x - x_d)^2 + (y - y_d)^2) is the root of
a sum that grows with the number of samples n, so it cannot be "within 0.1" independently of the run
length. We read it as the root mean square over the run, e = sqrt(mean_i d_i^2), where d_i is the
distance from the driven position at control step i to the controller's current planned path (the
"ideal position" is the nearest point of the path the controller is tracking).

Smoothness: cumulative |Δyaw| of the driven trajectory divided by the driven path length [rad/m].
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robotd.planning.kinematics import wrap_angle

FloatArray = NDArray[np.float64]


def point_to_polyline(point: ArrayLike, polyline: ArrayLike) -> float:
    """Distance [m] from a point (2,) to a polyline (P, 2); inf for an empty polyline."""
    p = np.asarray(point, dtype=float)[:2]
    line = np.asarray(polyline, dtype=float).reshape(-1, 2)
    if len(line) == 0:
        return math.inf
    if len(line) == 1:
        return float(np.hypot(*(line[0] - p)))
    a, b = line[:-1], line[1:]
    ab = b - a
    denom = np.einsum("ij,ij->i", ab, ab)
    t = np.where(denom > 0, np.einsum("ij,ij->i", p - a, ab) / np.where(denom > 0, denom, 1.0), 0.0)
    closest = a + np.clip(t, 0.0, 1.0)[:, None] * ab
    return float(np.min(np.hypot(closest[:, 0] - p[0], closest[:, 1] - p[1])))


def rms(values: ArrayLike) -> float | None:
    """Root mean square of the finite values, None when there are none."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return float(np.sqrt(np.mean(v * v))) if v.size else None


def polyline_length(points: ArrayLike) -> float:
    """Length [m] of a polyline (P, 2)."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    return float(np.hypot(*np.diff(p, axis=0).T).sum()) if len(p) > 1 else 0.0


def cumulative_turn(yaw: ArrayLike) -> float:
    """Sum of |Δyaw| [rad] along a sampled heading, each step wrapped to [-π, π)."""
    y = np.asarray(yaw, dtype=float)
    return float(np.abs(wrap_angle(np.diff(y))).sum()) if y.size > 1 else 0.0


def smoothness(yaw: ArrayLike, path_length: float) -> float | None:
    """Cumulative |Δyaw| per metre driven [rad/m]; None for a path shorter than 1 cm."""
    return cumulative_turn(yaw) / path_length if path_length > 0.01 else None


def turn_in_place(yaw: ArrayLike, v: ArrayLike, slow: float = 0.05) -> float:
    """|Δyaw| [rad] accumulated while the linear speed was below `slow` [m/s] (spinning on the spot)."""
    y = np.asarray(yaw, dtype=float)
    s = np.asarray(v, dtype=float)
    if y.size < 2:
        return 0.0
    d = np.abs(wrap_angle(np.diff(y)))
    return float(d[np.abs(s[:-1]) < slow].sum())


def percentile(values: ArrayLike, q: float) -> float | None:
    """q-th percentile of the finite values, None when there are none."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return float(np.percentile(v, q)) if v.size else None
