"""Obstacle points -> clusters -> circles (paper section 4.1).

Points closer than `cluster_distance` to each other are one cluster (connected components of the
neighbour graph, i.e. single linkage cut at that distance). Each cluster gets its minimum
enclosing circle (`cv2.minEnclosingCircle`); a cluster whose circle is larger than
`max_circle_radius` (a long wall, an L, a U) is cut in two at the median along its principal
axis, each part re-clustered and fitted again, until every circle is small enough.

A sensor sees only the near side of an obstacle. The enclosing circle of a visible arc sits on
the arc's chord, in front of the obstacle's centre. When the caller gives the position the points
were seen from (`viewpoint`; for points that trace visible surfaces, such as the camera's floor
contacts), a cluster that bulges towards it is fitted as a round obstacle instead:

1. the wedge model: the circle tangent to the two bearings that bound the cluster, its distance
   fitted to the measured ranges (one parameter: robust to range noise on shallow far arcs);
2. else a free least-squares circle, where the arc is long and clean enough to pin one down;
3. else the minimum enclosing circle.

Either way the returned circle covers every input point of its cluster (its radius grows to the
farthest point if need be). Radii are true size: the safety margin is not added here (the
tracker adds it). Units: metres, any fixed 2-D frame (the world frame in the daemon).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ArcFitParams:
    """When a fitted circle replaces the enclosing circle (only with a viewpoint).

    Free circle: min_points in the cluster; min_span_deg: the arc's angular extent seen from the
    fitted centre; max_rms: RMS distance of the points from the circle [m] (also at most
    max_rms_ratio times its radius); max_iterations: Gauss-Newton steps after the algebraic fit.
    Wedge model (tried first when `wedge`): wedge_min_points; wedge_max_rms_ratio: RMS range
    residual at most this times the radius (+ max_rms / 2); wedge_pad: the wedge is widened by
    this many bearing spacings per side (the camera's contacts stop about a column short of the
    silhouette); wedge_range_noise [1/m]: range noise expected at distance D is at least this
    times D^2 (a camera's range resolution falls with the square of the range), which widens
    the RMS allowance and the flank test;
    wedge_noise_sigmas: the flanks must lie at least as much farther than the middle as a flat
    face's would, less this many standard errors of that difference.
    radius_slack: a fitted circle (free or wedge) is kept up to this times max_radius. max_radius
    is where long clusters (walls) are split; a round obstacle of about that size (moving_crossing's
    r = 0.8 m crosser against the default 0.8 m) otherwise flips from frame to frame between its arc
    fit and the enclosing circle of its visible half (0.2 m smaller, its centre 0.4 m towards the
    camera), which the tracker reads as a sideways velocity.
    """

    min_points: int = 8
    min_span_deg: float = 50.0
    max_rms: float = 0.03
    max_rms_ratio: float = 0.15
    max_iterations: int = 5
    wedge: bool = True
    wedge_min_points: int = 4
    wedge_max_rms_ratio: float = 0.25
    wedge_pad: float = 1.0
    wedge_noise_sigmas: float = 2.0
    wedge_range_noise: float = 0.003
    radius_slack: float = 1.25  # a fitted round obstacle is kept up to this times max_radius (see below)


DEFAULT_ARC_FIT = ArcFitParams()


def cluster_labels(points: ArrayLike, cluster_distance: float) -> NDArray[np.int64]:
    """(N,2) points -> (N,) cluster label: points within `cluster_distance` [m] are connected."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    n = len(p)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    pairs = cKDTree(p).query_pairs(float(cluster_distance), output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs), dtype=np.int8), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    return labels.astype(np.int64)


def enclosing_circle(points: FloatArray) -> tuple[FloatArray, float]:
    """Minimum enclosing circle of (N,2) points: (centre (2,), radius) [m], covering every point."""
    origin = points.mean(axis=0)
    local = (points - origin).astype(np.float32)
    (cx, cy), r = cv2.minEnclosingCircle(local)
    centre = origin + np.array([cx, cy], dtype=np.float64)
    # float32 inside OpenCV: make sure, in float64, that every point is covered
    r = max(float(r), float(np.max(np.hypot(*(points - centre).T))))
    return centre, r


def fit_arc_circle(points: FloatArray, iterations: int = 5) -> tuple[FloatArray, float, float]:
    """Least-squares circle through (N,2) points: (centre, radius, RMS residual) [m].

    Algebraic (Kasa) fit, then Gauss-Newton on the geometric residuals |p - c| - r. Returns a NaN
    radius when the points do not define a circle (collinear, too few).
    """
    nan = (np.full(2, np.nan), math.nan, math.inf)
    if len(points) < 3:
        return nan
    origin = points.mean(axis=0)
    q = points - origin
    A = np.column_stack([q, np.ones(len(q))])
    rhs = -(q * q).sum(axis=1)
    sol, _, rank, _ = np.linalg.lstsq(A, rhs, rcond=None)
    if rank < 3:  # collinear (or coincident) points
        return nan
    c = -0.5 * sol[:2]
    r2 = float(c @ c - sol[2])
    if not (np.isfinite(c).all() and r2 > 0):
        return nan
    r = math.sqrt(r2)
    for _ in range(iterations):
        d = q - c
        dist = np.hypot(d[:, 0], d[:, 1])
        if np.any(dist < 1e-12):
            break
        J = np.column_stack([-d / dist[:, None], -np.ones(len(q))])
        step, *_ = np.linalg.lstsq(J, -(dist - r), rcond=None)
        c, r = c + step[:2], r + float(step[2])
        if float(np.abs(step).max()) < 1e-7:
            break
    resid = np.hypot(*(q - c).T) - r
    if not (np.isfinite(c).all() and math.isfinite(r) and r > 0):
        return nan
    return origin + c, r, float(np.sqrt(np.mean(resid * resid)))


def fit_known_radius(points: FloatArray, centre: ArrayLike, radius: float, iterations: int = 8) -> tuple[FloatArray, float]:
    """Centre of the circle of a known radius [m] nearest (N,2) points on its surface, by
    Gauss-Newton on the residuals |p - c| - radius from the initial centre (2,): (centre, RMS
    residual) [m]; NaN centre and inf residual when the points cannot place it (fewer than 3, or
    a degenerate step). A short arc places the centre well along its bisector (the points'
    distance) and poorly along the arc."""
    c = np.asarray(centre, dtype=float).reshape(2).copy()
    nan = (np.full(2, np.nan), math.inf)
    if len(points) < 3 or not (np.isfinite(c).all() and radius > 0):
        return nan
    for _ in range(iterations):
        d = points - c
        dist = np.hypot(d[:, 0], d[:, 1])
        if np.any(dist < 1e-9):
            return nan
        step, _, rank, _ = np.linalg.lstsq(-d / dist[:, None], radius - dist, rcond=None)
        if rank < 2:
            return nan
        c = c + step
        if float(np.abs(step).max()) < 1e-7:
            break
    if not np.isfinite(c).all():
        return nan
    resid = np.hypot(*(points - c).T) - radius
    return c, float(np.sqrt(np.mean(resid * resid)))


def _arc_circle(points: FloatArray, viewpoint: FloatArray, max_radius: float, arc: ArcFitParams) -> tuple[FloatArray, float] | None:
    """The least-squares circle of a cluster that is a clean arc bulging towards the viewpoint."""
    if len(points) < arc.min_points:
        return None
    c, r, rms = fit_arc_circle(points, arc.max_iterations)
    if not (math.isfinite(r) and r <= arc.radius_slack * max_radius and rms <= arc.max_rms
            and rms <= arc.max_rms_ratio * r):
        return None
    # convex towards the viewer: the centre lies beyond the arc, and the arc faces the viewer
    to_view = viewpoint - c
    if np.hypot(*to_view) <= np.median(np.hypot(*(points - viewpoint).T)):
        return None
    rel = points - c
    ang = np.arctan2(rel[:, 1], rel[:, 0])
    mean_dir = math.atan2(float(np.sin(ang).mean()), float(np.cos(ang).mean()))
    dev = (ang - mean_dir + math.pi) % (2 * math.pi) - math.pi
    if math.degrees(float(dev.max() - dev.min())) < arc.min_span_deg:
        return None
    facing = math.cos(mean_dir) * to_view[0] + math.sin(mean_dir) * to_view[1]
    if facing < 0.5 * float(np.hypot(*to_view)):
        return None
    cover = max(r, float(np.max(np.hypot(*rel.T))))
    return (c, cover) if cover <= arc.radius_slack * max_radius else None


def is_round(points: ArrayLike, viewpoint: ArrayLike, max_radius: float, arc: ArcFitParams = DEFAULT_ARC_FIT) -> bool:
    """True when a cluster of (N, 2) points [m] is a clean arc bulging towards viewpoint (2,) [m]:
    the near side of a round obstacle of radius up to arc.radius_slack * max_radius [m], not a
    wall, a corner or a box's face (the free arc fit of fit_circles; the wedge model fits flat faces too)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    return _arc_circle(p, np.asarray(viewpoint, dtype=np.float64).reshape(2), max_radius, arc) is not None


def _wedge_circle(points: FloatArray, viewpoint: FloatArray, max_radius: float, arc: ArcFitParams) -> tuple[FloatArray, float] | None:
    """The circle inscribed in the cluster's viewing wedge that best explains its ranges.

    Seen from the viewpoint, the cluster spans a wedge of bearings; a round obstacle is a circle
    tangent to both sides of it: centre on the bisector at distance D, radius D sin(half-angle).
    Along a bearing b from the bisector such a circle is first met at range D g(b) with
    g(b) = cos b - sqrt(sin^2(half) - sin^2 b), so D is a one-parameter linear least-squares fit
    of the measured ranges (noise lies along the rays; bearings are precise), well conditioned
    where a free circle through a shallow arc is not. The wedge is widened by `wedge_pad`
    bearing spacings per side: the points stop short of the silhouette by about a column.
    """
    if len(points) < arc.wedge_min_points:
        return None
    rel = points - viewpoint
    rng = np.hypot(rel[:, 0], rel[:, 1])
    if np.any(rng < 1e-6):
        return None
    ang = np.arctan2(rel[:, 1], rel[:, 0])
    mid = math.atan2(float(np.sin(ang).mean()), float(np.cos(ang).mean()))
    dev = (ang - mid + math.pi) % (2 * math.pi) - math.pi
    lo, hi = float(dev.min()), float(dev.max())
    spacing = float(np.median(np.diff(np.sort(dev)))) if len(dev) > 1 else 0.0
    half = 0.5 * (hi - lo) + arc.wedge_pad * spacing
    if not (0.0 < half < math.radians(60.0)):
        return None
    bis = mid + 0.5 * (lo + hi)
    b = dev - 0.5 * (lo + hi)  # bearings from the bisector
    s = math.sin(half)
    g = np.cos(b) - np.sqrt(np.maximum(s * s - np.sin(b) ** 2, 0.0))
    inner = np.abs(np.sin(b)) < 0.8 * s  # the edges depend most on the wedge's exact width
    use = inner if inner.sum() >= 3 else np.ones(len(b), dtype=bool)
    D = float(g[use] @ rng[use]) / float(g[use] @ g[use])
    r = D * s
    if not (math.isfinite(r) and 0.0 < r <= arc.radius_slack * max_radius):
        return None
    resid = rng - D * g
    rms = float(np.sqrt(np.mean(resid[use] ** 2)))
    if rms > arc.wedge_max_rms_ratio * r + 0.5 * arc.max_rms + arc.wedge_range_noise * D * D:
        return None
    # it must not curve around the viewer: the flanks at least as much farther than the middle
    # as a flat face's would be, give or take the range noise (an ultrasonic beam's arc at one
    # range, or the inside of a U, is not a round obstacle; a far flat face cannot be told from
    # one, and its wedge circle stays in the unseen space behind it)
    middle, flanks = np.abs(b) < 0.4 * half, np.abs(b) > 0.6 * half
    if middle.sum() >= 2 and flanks.sum() >= 2:
        rise = float(rng[flanks].mean() - rng[middle].mean())
        flat = float(rng[middle].mean()) * float(np.mean(1.0 / np.cos(b[flanks])) - np.mean(1.0 / np.cos(b[middle])))
        by_bearing = rng[np.argsort(b)]
        second = by_bearing[2:] - 2.0 * by_bearing[1:-1] + by_bearing[:-2]
        sigma = math.sqrt(float(np.mean(second**2)) / 6.0) if len(second) else 0.0  # per-point range noise
        sigma = max(sigma, arc.wedge_range_noise * D * D)
        noise = arc.wedge_noise_sigmas * sigma * math.sqrt(1.0 / middle.sum() + 1.0 / flanks.sum())
        if rise < flat - noise:
            return None
    c = viewpoint + D * np.array([math.cos(bis), math.sin(bis)])
    cover = max(r, float(np.max(np.hypot(*(points - c).T))))
    return (c, cover) if cover <= arc.radius_slack * max_radius else None


def _fit_cluster(
    points: FloatArray,
    cluster_distance: float,
    max_radius: float,
    viewpoint: FloatArray | None,
    arc: ArcFitParams,
    out: list[tuple[FloatArray, float]],
    depth: int = 0,
) -> None:
    if viewpoint is not None:
        fitted = _wedge_circle(points, viewpoint, max_radius, arc) if arc.wedge else None
        if fitted is None:
            fitted = _arc_circle(points, viewpoint, max_radius, arc)
        if fitted is not None:
            out.append(fitted)
            return
    centre, r = enclosing_circle(points)
    if r <= max_radius or len(points) < 2 or depth > 40:
        out.append((centre, r))
        return
    # too big: cut at the median along the principal axis, then each part's own clusters
    q = points - points.mean(axis=0)
    _, _, vt = np.linalg.svd(q, full_matrices=False)
    t = q @ vt[0]
    order = np.argsort(t, kind="stable")
    half = len(points) // 2
    for part in (points[order[:half]], points[order[half:]]):
        labels = cluster_labels(part, cluster_distance)
        for k in range(int(labels.max()) + 1):
            _fit_cluster(part[labels == k], cluster_distance, max_radius, viewpoint, arc, out, depth + 1)


def fit_circles(
    points: ArrayLike,
    *,
    cluster_distance: float,
    max_circle_radius: float,
    viewpoint: ArrayLike | None = None,
    arc_fit: ArcFitParams = DEFAULT_ARC_FIT,
) -> tuple[FloatArray, FloatArray]:
    """Obstacle points -> covering circles.

    points: (N,2) [m] in one frame (the world frame); rows with NaN or inf are dropped.
    cluster_distance: points closer than this [m] belong to one obstacle.
    max_circle_radius: larger clusters are split until every circle is at most this big [m]
    (a single cluster smaller than it stays one circle).
    viewpoint: optional (2,) sensor position [m] in the same frame; enables the arc fit for the
    near sides of round obstacles. A fitted round obstacle's circle may be up to
    arc_fit.radius_slack times max_circle_radius (its own size, not a piece of a split cluster).
    Returns (centres (K,2) [m], radii (K,) [m]); every input point lies inside some circle.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.size == 0:
        return np.zeros((0, 2)), np.zeros(0)
    p = p.reshape(-1, 2)
    p = p[np.isfinite(p).all(axis=1)]
    if len(p) == 0:
        return np.zeros((0, 2)), np.zeros(0)
    if not (cluster_distance > 0 and max_circle_radius > 0):
        raise ValueError(
            f"cluster_distance ({cluster_distance}) and max_circle_radius ({max_circle_radius}) must be > 0"
        )
    vp = None
    if viewpoint is not None:
        vp = np.asarray(viewpoint, dtype=np.float64).reshape(2)
        if not np.isfinite(vp).all():
            vp = None
    labels = cluster_labels(p, cluster_distance)
    circles: list[tuple[FloatArray, float]] = []
    for k in range(int(labels.max()) + 1):
        _fit_cluster(p[labels == k], cluster_distance, max_circle_radius, vp, arc_fit, circles)
    centres = np.array([c for c, _ in circles], dtype=np.float64).reshape(-1, 2)
    radii = np.array([r for _, r in circles], dtype=np.float64)
    return centres, radii
