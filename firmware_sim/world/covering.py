"""Cover a simple polygon (convex or not) with circles, for the planner's obstacle model.

The planner models obstacles as circles and superquadrics; a polygon (a wall, a U, an L) is
handed to it as circles whose union contains the polygon and reaches at most `tolerance`
metres beyond it.

Method. A circle centred at a point p inside the polygon with radius dist(p, boundary) + tolerance
reaches at most `tolerance` outside it (any outside point q is at least dist(p, boundary) +
dist(q, polygon) away from p). The polygon is sampled: points every g / 2 along the boundary
(g = tolerance / 2), a square grid of spacing g in a band along it, and squares of side 4 g deeper
inside. Candidate centres are the samples and points of the medial axis (Voronoi vertices of the
boundary samples that lie inside). Greedy set cover: walking the boundary in order (then the inside
samples, those the fewest circles reach first), the next uncovered sample is served by the circle,
among those reaching it, that covers the most uncovered samples (a point sample counts as covered
when it lies g / 2 inside a circle, a deep square when it lies wholly inside). A final exact pass
covers any sliver the samples missed with a small circle around it, so the union always contains
the polygon. Frame: whatever frame the polygon is given in; metres.
"""

from __future__ import annotations

import numpy as np
import shapely
from numpy.typing import NDArray
from scipy import sparse
from scipy.spatial import cKDTree

FloatArray = NDArray[np.float64]

_CIRCLE_QUAD_SEGS = 16  # polygonal circles (inscribed) used only to verify the cover


def cover_polygon(polygon: shapely.Polygon, tolerance: float = 0.05) -> tuple[FloatArray, FloatArray]:
    """Circles covering `polygon`: centres (K, 2) [m] and radii (K,) [m].

    tolerance [m] > 0: how far beyond the polygon the circles may reach; smaller means more circles.
    """
    if tolerance <= 0:
        raise ValueError(f"tolerance must be > 0, got {tolerance}")
    g = tolerance / 2.0
    big = 4.0 * g  # side of the coarse squares deep inside
    shapely.prepare(polygon)
    fine = _grid_inside(polygon, g)
    fine_depth = shapely.distance(polygon.boundary, shapely.points(fine))
    coarse = _grid_inside(polygon, big)
    coarse_depth = shapely.distance(polygon.boundary, shapely.points(coarse))
    coarse_ok = coarse_depth >= big / np.sqrt(2.0)  # the whole coarse square lies inside
    coarse, coarse_depth = coarse[coarse_ok], coarse_depth[coarse_ok]
    band = fine_depth < big / np.sqrt(2.0) + g  # fine samples only where the coarse squares stop
    rim = shapely.get_coordinates(shapely.segmentize(polygon.exterior, 0.5 * g))
    samples = np.vstack([fine[band], rim, coarse])
    margins = np.concatenate([np.full(int(band.sum()) + len(rim), 0.5 * g), np.full(len(coarse), big / np.sqrt(2.0))])
    medial = _medial_points(polygon, rim)
    centres_c = np.vstack([samples, medial])
    depth = np.concatenate(
        [fine_depth[band], np.zeros(len(rim)), coarse_depth, shapely.distance(polygon.boundary, shapely.points(medial))]
    )
    radius = depth + tolerance
    # covers[j, i]: sample i (a point, or a coarse square) lies inside candidate circle j with its margin
    tree = cKDTree(samples)
    hits = tree.query_ball_point(centres_c, radius - 0.5 * g)
    rows = np.repeat(np.arange(len(centres_c)), [len(h) for h in hits])
    cols = np.concatenate([np.asarray(h, dtype=np.int64) for h in hits])
    keep = np.hypot(*(centres_c[rows] - samples[cols]).T) + margins[cols] <= radius[rows]
    rows, cols = rows[keep], cols[keep]
    covers = sparse.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(len(centres_c), len(samples)))
    n_band = int(band.sum())
    covered_by = covers.T.tocsr()
    hardness = np.diff(covered_by.indptr)  # how many candidate circles reach each sample
    uncovered = np.ones(len(samples), dtype=bool)
    chosen: list[int] = []
    while uncovered.any():
        # walk the boundary in order, then the inside hardest first; each target is served by the
        # circle that covers the most uncovered samples among those that reach it
        open_rim = np.flatnonzero(uncovered[n_band : n_band + len(rim)])
        if open_rim.size:
            t = n_band + int(open_rim[0])
        else:
            t = int(np.flatnonzero(uncovered)[np.argmin(hardness[uncovered])])
        able = covered_by.indices[covered_by.indptr[t] : covered_by.indptr[t + 1]]
        gain = covers[able] @ uncovered.astype(float)
        j = int(able[np.argmax(gain)])
        chosen.append(j)
        uncovered[covers.indices[covers.indptr[j] : covers.indptr[j + 1]]] = False
    centres = [centres_c[j] for j in chosen]
    radii = [float(radius[j]) for j in chosen]
    _cover_slivers(polygon, centres, radii)
    return np.array(centres).reshape(-1, 2), np.array(radii)


def _grid_inside(polygon: shapely.Polygon, step: float) -> FloatArray:
    """Centres of a square grid of spacing step [m] over the polygon's bounds that lie inside it."""
    xmin, ymin, xmax, ymax = polygon.bounds
    gx, gy = np.meshgrid(np.arange(xmin + 0.5 * step, xmax, step), np.arange(ymin + 0.5 * step, ymax, step))
    grid = np.stack([gx.ravel(), gy.ravel()], axis=1)
    return grid[shapely.contains_xy(polygon, grid[:, 0], grid[:, 1])]


def _medial_points(polygon: shapely.Polygon, rim: FloatArray) -> FloatArray:
    """Vertices of the Voronoi diagram of the boundary samples that lie inside: the medial axis, sampled."""
    edges = shapely.voronoi_polygons(shapely.multipoints(rim), only_edges=True)
    pts = np.unique(np.round(shapely.get_coordinates(edges), 9), axis=0)
    return pts[shapely.contains_xy(polygon, pts[:, 0], pts[:, 1])]


def _cover_slivers(polygon: shapely.Polygon, centres: list[FloatArray], radii: list[float]) -> None:
    """Append circles around whatever part of the polygon the circles do not yet contain."""
    discs = shapely.buffer(shapely.points(np.array(centres).reshape(-1, 2)), np.array(radii), quad_segs=_CIRCLE_QUAD_SEGS)
    rest = shapely.difference(polygon, shapely.union_all(discs))
    for piece in shapely.get_parts(rest):
        if piece.is_empty:
            continue
        ring = shapely.get_coordinates(piece)
        c = ring.mean(axis=0)
        centres.append(c)
        radii.append(float(np.max(np.hypot(*(ring - c).T))) * (1.0 + 1e-9) + 1e-9)
