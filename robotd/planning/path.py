"""Paths as polylines: arc length, projection of points, and clamped B-spline sampling.

A path is a (P, 2) array of points [m] in the map frame, P >= 2.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike
from scipy.interpolate import BSpline

from .obstacles import FloatArray


def arc_length(path: ArrayLike) -> FloatArray:
    """Cumulative arc length at each vertex, (..., P), starting at 0 [m]."""
    p = np.asarray(path, dtype=float)
    seg = np.linalg.norm(np.diff(p, axis=-2), axis=-1)
    return np.concatenate([np.zeros(seg.shape[:-1] + (1,)), np.cumsum(seg, axis=-1)], axis=-1)


def length(path: ArrayLike) -> FloatArray:
    """Total length of one path (P, 2) or of a batch (..., P, 2) [m]."""
    p = np.asarray(path, dtype=float)
    return np.linalg.norm(np.diff(p, axis=-2), axis=-1).sum(axis=-1)


def turning(path: ArrayLike) -> FloatArray:
    """Total absolute heading change along the path(s) [rad], (...)."""
    d = np.diff(np.asarray(path, dtype=float), axis=-2)
    h = np.arctan2(d[..., 1], d[..., 0])
    dh = np.diff(h, axis=-1)
    return np.abs((dh + np.pi) % (2 * np.pi) - np.pi).sum(axis=-1)


@dataclass(frozen=True)
class Projection:
    """Nearest points on a path: arc length s [m], distance [m], tangent heading [rad], segment index."""

    s: FloatArray
    distance: FloatArray
    heading: FloatArray
    segment: np.ndarray


def project(points: ArrayLike, path: ArrayLike, s_path: ArrayLike | None = None) -> Projection:
    """Project points (..., 2) onto the polyline path (P, 2); all results have shape (...).

    The nearest vertex is found first; the exact foot point is then taken on the segments on
    either side of it (exact for the nearest segment whenever the path turns by less than 90°
    between vertices, which holds for the densely sampled paths used here).
    """
    pts = np.asarray(points, dtype=float)
    p = np.asarray(path, dtype=float)
    s_path = arc_length(p) if s_path is None else np.asarray(s_path, dtype=float)
    n = len(p)
    flat = pts.reshape(-1, 2)
    d2v = (flat[:, None, 0] - p[:, 0]) ** 2 + (flat[:, None, 1] - p[:, 1]) ** 2  # (M, P)
    iv = np.argmin(d2v, axis=1)
    # candidate segments: the one ending at the vertex and the one starting there
    seg = np.stack([np.clip(iv - 1, 0, n - 2), np.clip(iv, 0, n - 2)], axis=1)  # (M, 2)
    a = p[seg]
    ab = p[seg + 1] - a
    ab2 = np.maximum((ab**2).sum(-1), 1e-12)
    rel = flat[:, None, :] - a
    u = np.clip((rel * ab).sum(-1) / ab2, 0.0, 1.0)
    foot = a + u[..., None] * ab
    d2 = ((flat[:, None, :] - foot) ** 2).sum(-1)
    pick = np.argmin(d2, axis=1)
    rows = np.arange(len(flat))
    best = seg[rows, pick]
    ub = u[rows, pick]
    s = s_path[best] + ub * np.sqrt(ab2[rows, pick])
    heading = np.arctan2(ab[rows, pick, 1], ab[rows, pick, 0])
    shape = pts.shape[:-1]
    return Projection(
        s=s.reshape(shape),
        distance=np.sqrt(d2[rows, pick]).reshape(shape),
        heading=heading.reshape(shape),
        segment=best.reshape(shape),
    )


def point_at(path: ArrayLike, s: ArrayLike, s_path: ArrayLike | None = None) -> FloatArray:
    """Points at arc lengths s (clamped to the path), shape s.shape + (2,)."""
    p = np.asarray(path, dtype=float)
    s_path = arc_length(p) if s_path is None else np.asarray(s_path, dtype=float)
    s = np.clip(np.asarray(s, dtype=float), 0.0, s_path[-1])
    return np.stack([np.interp(s, s_path, p[:, 0]), np.interp(s, s_path, p[:, 1])], axis=-1)


def resample(path: ArrayLike, spacing: float) -> FloatArray:
    """The same path with vertices every `spacing` metres (end point kept)."""
    p = np.asarray(path, dtype=float)
    s_path = arc_length(p)
    n = max(2, int(np.ceil(s_path[-1] / spacing)) + 1)
    return point_at(p, np.linspace(0.0, s_path[-1], n), s_path)


@lru_cache(maxsize=32)
def bspline_basis(n_ctrl: int, n_samples: int, degree: int = 3) -> FloatArray:
    """(n_samples, n_ctrl) basis of a clamped uniform B-spline: curve = basis @ control points.

    The curve starts at the first control point and ends at the last, and lies in the convex hull
    of the control points.
    """
    k = min(degree, n_ctrl - 1)
    inner = np.linspace(0.0, 1.0, n_ctrl - k + 1)
    knots = np.concatenate([np.zeros(k), inner, np.ones(k)])
    x = np.linspace(0.0, 1.0, n_samples)
    basis = BSpline.design_matrix(x, knots, k).toarray()
    basis.setflags(write=False)
    return basis
