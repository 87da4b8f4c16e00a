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
    return np.concatenate([np.zeros((*seg.shape[:-1], 1)), np.cumsum(seg, axis=-1)], axis=-1)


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


@dataclass(frozen=True)
class PathIndex:
    """A polyline (P, 2) [m] with its segments precomputed, for repeated projections (the
    controller builds one per adopted path; the local planner projects every rollout onto it).

    s: arc length at each vertex [m]; a: segment starts (P-1, 2); ab: segment vectors;
    len2: squared segment lengths (floored at 1e-12); heading: segment headings [rad];
    v2: squared norm of each vertex (for the nearest-vertex search as one matrix product).
    """

    points: FloatArray
    s: FloatArray
    a: FloatArray
    ab: FloatArray
    len2: FloatArray
    heading: FloatArray
    v2: FloatArray

    @staticmethod
    def build(path: ArrayLike, s_path: ArrayLike | None = None) -> PathIndex:
        p = np.ascontiguousarray(np.asarray(path, dtype=float))
        if p.ndim != 2 or p.shape[0] < 2 or p.shape[1] != 2:
            raise ValueError(f"a path needs shape (P >= 2, 2), got {p.shape}")
        s = arc_length(p) if s_path is None else np.asarray(s_path, dtype=float)
        ab = p[1:] - p[:-1]
        return PathIndex(
            points=p,
            s=s,
            a=p[:-1],
            ab=ab,
            len2=np.maximum((ab**2).sum(-1), 1e-12),
            heading=np.arctan2(ab[:, 1], ab[:, 0]),
            v2=(p**2).sum(-1),
        )

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def window(self, first: int, last: int) -> PathIndex:
        """Vertices first..last-1 (at least two) as an index of their own (views, no copies)."""
        first = max(0, min(first, len(self) - 2))
        last = max(first + 2, min(last, len(self)))
        return PathIndex(
            self.points[first:last],
            self.s[first:last],
            self.a[first : last - 1],
            self.ab[first : last - 1],
            self.len2[first : last - 1],
            self.heading[first : last - 1],
            self.v2[first:last],
        )

    def project(self, points: ArrayLike) -> Projection:
        """See `project`."""
        pts = np.asarray(points, dtype=float)
        flat = pts.reshape(-1, 2)
        n = len(self)
        # nearest vertex: argmin |q - v|^2 = argmin (|v|^2 - 2 q.v)
        iv = np.argmin(self.v2 - 2.0 * (flat @ self.points.T), axis=1)
        # candidate segments: the one ending at the vertex and the one starting there, both in one
        # (2, N) batch; the second wins only where strictly nearer (np.minimum/np.maximum: the
        # values of np.clip without its Python-level dispatch)
        seg = np.stack([np.maximum(iv - 1, 0), np.minimum(iv, n - 2)])
        a, ab = self.a[seg], self.ab[seg]
        rx, ry = flat[:, 0] - a[..., 0], flat[:, 1] - a[..., 1]
        u = np.minimum(np.maximum((rx * ab[..., 0] + ry * ab[..., 1]) / self.len2[seg], 0.0), 1.0)
        dx, dy = rx - u * ab[..., 0], ry - u * ab[..., 1]
        d2 = dx * dx + dy * dy
        second = d2[1] < d2[0]
        best_d2 = np.where(second, d2[1], d2[0])
        best_seg = np.where(second, seg[1], seg[0])
        best_u = np.where(second, u[1], u[0])
        s = self.s[best_seg] + best_u * np.sqrt(self.len2[best_seg])
        shape = pts.shape[:-1]
        return Projection(
            s=s.reshape(shape),
            distance=np.sqrt(best_d2).reshape(shape),
            heading=self.heading[best_seg].reshape(shape),
            segment=best_seg.reshape(shape),
        )


def project(points: ArrayLike, path: ArrayLike, s_path: ArrayLike | None = None) -> Projection:
    """Project points (..., 2) onto the polyline path (P, 2); all results have shape (...).

    The nearest vertex is found first; the exact foot point is then taken on the segments on
    either side of it (exact for the nearest segment whenever the path turns by less than 90°
    between vertices, which holds for the densely sampled paths used here). Repeated projections
    onto one path: build a `PathIndex` once.
    """
    return PathIndex.build(path, s_path).project(points)


def point_at(path: ArrayLike, s: ArrayLike, s_path: ArrayLike | None = None) -> FloatArray:
    """Points at arc lengths s (clamped to the path), shape s.shape + (2,)."""
    p = np.asarray(path, dtype=float)
    s_arc: FloatArray = arc_length(p) if s_path is None else np.asarray(s_path, dtype=float)
    at = np.clip(np.asarray(s, dtype=float), 0.0, s_arc[-1])
    return np.stack([np.interp(at, s_arc, p[:, 0]), np.interp(at, s_arc, p[:, 1])], axis=-1)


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
