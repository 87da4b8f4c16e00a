"""The route layer: which way round the obstacles, found by a complete search.

From the H raster of the inflated obstacles (clearance_map, the robot's circle radius and safety
margin included) the free space is a lattice of cells with H >= 0 inside the workspace shrunk by
the robot's radius. A Dijkstra search over the 8-connected lattice (diagonal moves only where both
orthogonal neighbours are free: no corner cutting) finds the shortest lattice route from the
start to the goal, or proves that none exists at that resolution; the lattice route is then
shortened by line-of-sight (any-angle) to a polyline of few corners. The polyline supplies the
topology (the homotopy class) and the seeds of the B-spline path the MPA optimises; the MPA's
fitness decides the final shape.

A search that fails on the coarse lattice is repeated on the raster's own resolution before the
goal is declared unreachable, so a passage narrower than a coarse cell is not lost. Unknown space
(nothing in the obstacle set) is free. All coordinates in the map frame [m].
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import numpy as np
from scipy.ndimage import label
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from .clearance_map import ClearanceMap
from .obstacles import FloatArray

_PROXIMITY_H = 0.8  # pseudo distance below which a lattice step costs more (the planner's d0)
_PROXIMITY_WEIGHT = 2.0  # a step along a wall costs up to 1 + this times its length
_SIGHT_H = 0.5  # a shortcut keeps at least this pseudo distance, or what its ends have if less


class RouteStatus(StrEnum):
    FOUND = "found"
    NO_ROUTE = "no route"  # proven: start and goal lie in different free components
    START_BLOCKED = "start blocked"  # no free cell near the start


@dataclass(frozen=True)
class Route:
    """status; polyline (R, 2) [m] from start to goal (empty without a route); length [m];
    cells: free cells of the lattice searched; resolution [m] of that lattice."""

    status: RouteStatus
    polyline: FloatArray
    length: float
    cells: int
    resolution: float


def find_route(
    cmap: ClearanceMap,
    start: FloatArray,
    goal: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    stride: int = 2,
    snap: float = 1.0,
) -> Route:
    """Shortest any-angle route from start (2,) to goal (2,) through the free cells of cmap inside
    the box [lo, hi] (the workspace shrunk by the robot's radius). stride: the coarse lattice takes
    every stride-th raster cell; snap [m]: a start or goal inside the inflated margin (a robot that
    stands close to something) is joined to the nearest free cell within this distance."""
    route = _search(cmap, start, goal, lo, hi, stride, snap)
    if route.status is not RouteStatus.FOUND and stride > 1:
        route = _search(cmap, start, goal, lo, hi, 1, snap)
    return route


def _search(cmap: ClearanceMap, start, goal, lo, hi, stride: int, snap: float) -> Route:
    res = cmap.resolution * stride
    vals = cmap.values[::stride, ::stride]
    ny, nx = vals.shape
    xs = cmap.origin[0] + res * np.arange(nx)
    ys = cmap.origin[1] + res * np.arange(ny)
    inside = ((xs >= lo[0]) & (xs <= hi[0]))[None, :] & ((ys >= lo[1]) & (ys <= hi[1]))[:, None]
    free = (vals >= 0.0) & inside
    s_cell = _nearest_free(free, xs, ys, start, snap)
    g_cell = _nearest_free(free, xs, ys, goal, snap)
    empty = np.zeros((0, 2))
    if s_cell is None:
        return Route(RouteStatus.START_BLOCKED, empty, float("inf"), int(free.sum()), res)
    if g_cell is None:
        return Route(RouteStatus.NO_ROUTE, empty, float("inf"), int(free.sum()), res)
    labels, _ = label(free, structure=np.ones((3, 3)))  # 8-connectivity (refined by the graph below)
    if labels[s_cell] != labels[g_cell]:
        return Route(RouteStatus.NO_ROUTE, empty, float("inf"), int(free.sum()), res)
    comp = labels == labels[s_cell]
    ids = -np.ones(free.shape, dtype=np.int64)
    cells = np.flatnonzero(comp.ravel())
    ids.ravel()[cells] = np.arange(len(cells))
    jj, ii = np.divmod(cells, nx)
    penalty = 1.0 + _PROXIMITY_WEIGHT * np.clip(1.0 - vals / _PROXIMITY_H, 0.0, 1.0)
    rows, cols, wts = [], [], []
    for dj, di in ((0, 1), (1, 0), (1, 1), (1, -1)):
        tj, ti = jj + dj, ii + di
        ok = (tj < ny) & (ti >= 0) & (ti < nx)
        ok[ok] = comp[tj[ok], ti[ok]]
        if dj and di:  # diagonal: both orthogonal neighbours free (no corner cutting)
            ok[ok] = comp[tj[ok], ii[ok]] & comp[jj[ok], ti[ok]]
        rows.append(ids[jj[ok], ii[ok]])
        cols.append(ids[tj[ok], ti[ok]])
        # length times the mean proximity penalty of the two cells: the route keeps off walls
        # where it can (the middle of corridors and doors), which leaves the B-spline room
        pen = 0.5 * (penalty[jj[ok], ii[ok]] + penalty[tj[ok], ti[ok]])
        wts.append(pen * res * (np.sqrt(2.0) if dj and di else 1.0))
    r, c, w = np.concatenate(rows), np.concatenate(cols), np.concatenate(wts)
    graph = coo_matrix((np.concatenate([w, w]), (np.concatenate([r, c]), np.concatenate([c, r]))), shape=(len(cells),) * 2).tocsr()
    src, dst = int(ids[s_cell]), int(ids[g_cell])
    dist, pred = dijkstra(graph, indices=src, return_predecessors=True, min_only=False)
    if not np.isfinite(dist[dst]):
        return Route(RouteStatus.NO_ROUTE, empty, float("inf"), int(free.sum()), res)
    chain = [dst]
    while chain[-1] != src:
        chain.append(int(pred[chain[-1]]))
    flat = cells[np.array(chain[::-1])]
    pts = np.stack([xs[flat % nx], ys[flat // nx]], axis=1)
    pts = np.concatenate([np.asarray(start, float)[None, :2], pts, np.asarray(goal, float)[None, :2]])
    poly = _string_pull(pts, cmap, res)
    return Route(RouteStatus.FOUND, poly, float(np.linalg.norm(np.diff(poly, axis=0), axis=1).sum()), int(free.sum()), res)


def _nearest_free(free: np.ndarray, xs: FloatArray, ys: FloatArray, p: FloatArray, snap: float) -> tuple[int, int] | None:
    i = int(np.clip(np.rint((p[0] - xs[0]) / (xs[1] - xs[0])), 0, len(xs) - 1))
    j = int(np.clip(np.rint((p[1] - ys[0]) / (ys[1] - ys[0])), 0, len(ys) - 1))
    if free[j, i]:
        return (j, i)
    r = int(np.ceil(snap / (xs[1] - xs[0])))
    j0, j1, i0, i1 = max(0, j - r), min(len(ys), j + r + 1), max(0, i - r), min(len(xs), i + r + 1)
    sub = free[j0:j1, i0:i1]
    if not sub.any():
        return None
    jj, ii = np.nonzero(sub)
    d2 = (xs[i0 + ii] - p[0]) ** 2 + (ys[j0 + jj] - p[1]) ** 2
    k = int(np.argmin(d2))
    if d2[k] > snap * snap:
        return None
    return (int(j0 + jj[k]), int(i0 + ii[k]))


def _visible(cmap: ClearanceMap, a: FloatArray, b: FloatArray, step: float) -> bool:
    """Whether the segment a-b keeps _SIGHT_H of pseudo distance (or the lower of its ends' own)."""
    n = max(2, int(np.ceil(np.linalg.norm(b - a) / step)) + 1)
    t = np.linspace(0.0, 1.0, n)[:, None]
    h = cmap.lookup(a + t * (b - a))
    need = max(0.0, min(_SIGHT_H, float(h[0]), float(h[-1])))
    return bool(np.all(h >= need))


def _string_pull(pts: FloatArray, cmap: ClearanceMap, res: float) -> FloatArray:
    """Greedy line-of-sight shortening: from each kept corner, the farthest lattice point still in
    sight (exponential then binary search along the chain). The first and last points (the exact
    start and goal, which may lie in the margin) are kept."""
    step = 0.5 * cmap.resolution
    out = [pts[0]]
    i, n = 0, len(pts)
    while i < n - 1:
        # a start inside the margin: leave it by the lattice's first move
        if i == 0 and cmap.lookup(pts[0]) < 0.0:
            i = 1
            out.append(pts[1])
            continue
        lo_j, hop = i + 1, 1
        while lo_j + hop < n and _visible(cmap, pts[i], pts[lo_j + hop], step):
            lo_j += hop
            hop *= 2
        hi_j = min(lo_j + hop, n)  # first index known (or assumed) not visible
        while hi_j - lo_j > 1:
            mid = (lo_j + hi_j) // 2
            if _visible(cmap, pts[i], pts[mid], step):
                lo_j = mid
            else:
                hi_j = mid
        i = lo_j
        out.append(pts[i])
    return np.array(out)
