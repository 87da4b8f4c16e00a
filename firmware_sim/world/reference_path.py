"""Reference path: a near-shortest collision-free path for a disc robot, independent of the planners.

Visibility graph: every obstacle is grown by the robot radius (shapely buffer; default
RobotParams().inflation of the robot description, the radius the planners inflate obstacles by), the field is shrunk by it,
and the free space is what remains. A shortest path in a polygonal free space bends only at its
reflex corners, so those corners plus start and goal are the graph's nodes; two nodes are joined
when the straight segment stays in the free space, weighted by its length; Dijkstra
(scipy.sparse.csgraph) finds the shortest path.

Approximations, all on the short side so that the reference stays a lower bound: grown circles
are 32-gons inscribed in the true grown circle, grown superquadrics and polygons are shapely
buffers with inscribed arcs, simplified inward by at most 5 mm. Moving obstacles are left out by
default (the static shortest path is then a lower bound for any run among them).
Frame: the world frame; metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from numpy.typing import NDArray
from scipy import sparse
from scipy.sparse.csgraph import dijkstra

from robotd.description import RobotParams

from .geometry import superquadric_outline
from .scenario import CircleSpec, PolygonSpec, Scenario, SuperquadricSpec

FloatArray = NDArray[np.float64]

CIRCLE_VERTICES = 32
BUFFER_QUAD_SEGS = 4
SIMPLIFY_TOLERANCE = 0.005  # [m]


@dataclass(frozen=True)
class ReferencePath:
    """A path (P, 2) [m] from start to goal, its length [m] and the robot radius it clears [m]."""

    path: FloatArray
    length: float
    radius: float


def grown_obstacles(scenario: Scenario, radius: float, include_moving: bool = False) -> list[shapely.Polygon]:
    """Each obstacle (at t = 0) grown by radius [m], as polygons slightly inside the true grown shape."""
    out: list[shapely.Polygon] = []
    for spec in scenario.obstacles:
        if not include_moving and (spec.velocity[0] != 0.0 or spec.velocity[1] != 0.0):
            continue
        if isinstance(spec, CircleSpec):
            s = np.linspace(0.0, 2.0 * np.pi, CIRCLE_VERTICES, endpoint=False)
            r = spec.radius + radius
            out.append(shapely.Polygon(np.c_[spec.center[0] + r * np.cos(s), spec.center[1] + r * np.sin(s)]))
            continue
        if isinstance(spec, SuperquadricSpec):
            base = shapely.Polygon(superquadric_outline(spec.semi_axes, spec.exponents, spec.yaw) + np.asarray(spec.center))
        elif isinstance(spec, PolygonSpec):
            base = shapely.Polygon(spec.vertices)
        else:  # pragma: no cover
            continue
        grown = base.buffer(radius, quad_segs=BUFFER_QUAD_SEGS)
        # simplify toward the inside only: intersect with the unsimplified shape
        out.append(shapely.intersection(grown.simplify(SIMPLIFY_TOLERANCE), grown).buffer(0))
    return out


def free_space(scenario: Scenario, radius: float, include_moving: bool = False) -> shapely.Geometry:
    """Where the centre of a disc of the given radius [m] may be: the shrunk field minus grown obstacles."""
    w, h = scenario.world.width, scenario.world.height
    field = shapely.box(radius, radius, w - radius, h - radius)
    grown = grown_obstacles(scenario, radius, include_moving)
    if not grown:
        return field
    return shapely.difference(field, shapely.union_all(grown))


def _reflex_vertices(geom: shapely.Geometry) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Corners of the free space where its boundary turns away from it (the obstacles' convex corners).

    Returns the corners (R, 2) and, for each, the previous and next vertex of its ring (R, 2) each.
    """
    pts, prevs, nexts = [], [], []
    for poly in shapely.get_parts(geom):
        if not isinstance(poly, shapely.Polygon):
            continue
        poly = shapely.orient_polygons(poly)  # exterior CCW, holes CW: free space always on the left
        for ring in [poly.exterior, *poly.interiors]:
            c = np.asarray(ring.coords)[:-1]
            if len(c) < 3:
                continue
            prev, nxt = np.roll(c, 1, axis=0), np.roll(c, -1, axis=0)
            a, b = c - prev, nxt - c
            reflex = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0] < -1e-12
            pts.append(c[reflex])
            prevs.append(prev[reflex])
            nexts.append(nxt[reflex])
    if not pts:
        z = np.zeros((0, 2))
        return z, z, z
    return np.vstack(pts), np.vstack(prevs), np.vstack(nexts)


def _tangent_at(p: FloatArray, prev: FloatArray, nxt: FloatArray, q: FloatArray) -> NDArray[np.bool_]:
    """Whether the segment p -> q leaves the corner p tangentially: both ring neighbours on one side.

    A shortest path through a reflex corner touches the obstacle there without entering it, so only
    such segments can be on it (the classic bitangent filter of visibility graphs).
    """
    d = q - p
    s1 = d[:, 0] * (prev[:, 1] - p[:, 1]) - d[:, 1] * (prev[:, 0] - p[:, 0])
    s2 = d[:, 0] * (nxt[:, 1] - p[:, 1]) - d[:, 1] * (nxt[:, 0] - p[:, 0])
    return s1 * s2 >= -1e-12


def reference_path(
    scenario: Scenario, radius: float | None = None, include_moving: bool = False
) -> ReferencePath | None:
    """The shortest start-to-goal path for a disc of `radius` [m] (default RobotParams().inflation).

    None when the goal cannot be reached (or start or goal lies inside a grown obstacle).
    """
    r = RobotParams().inflation if radius is None else float(radius)
    free = free_space(scenario, r, include_moving)
    check = free.buffer(1e-7)  # segments that graze the boundary count as free
    shapely.prepare(check)
    start = np.array([scenario.start.x, scenario.start.y])
    goal = np.array([scenario.goal.x, scenario.goal.y])
    if not (shapely.covers(check, shapely.Point(start)) and shapely.covers(check, shapely.Point(goal))):
        return None
    if shapely.covers(check, shapely.LineString([start, goal])):
        length = float(np.hypot(*(goal - start)))
        return ReferencePath(np.vstack([start, goal]), length, r)
    corners, prev, nxt = _reflex_vertices(free)
    nodes = np.vstack([start, goal, corners])
    n = len(nodes)
    i, j = np.triu_indices(n, k=1)
    # start and goal (rows 0, 1) have no neighbours: any direction is tangent there
    ends = np.vstack([start, goal])
    prev_all, next_all = np.vstack([ends, prev]), np.vstack([ends, nxt])
    tangent = _tangent_at(nodes[i], prev_all[i], next_all[i], nodes[j]) & _tangent_at(
        nodes[j], prev_all[j], next_all[j], nodes[i]
    )
    i, j = i[tangent], j[tangent]
    lines = shapely.linestrings(np.stack([nodes[i], nodes[j]], axis=1))
    ok = shapely.covers(check, lines)
    i, j = i[ok], j[ok]
    w = np.hypot(*(nodes[i] - nodes[j]).T)
    graph = sparse.coo_matrix((w, (i, j)), shape=(n, n)).tocsr()
    dist, pred = dijkstra(graph, directed=False, indices=0, return_predecessors=True)
    if not np.isfinite(dist[1]):
        return None
    order = [1]
    while order[-1] != 0:
        order.append(int(pred[order[-1]]))
    path = nodes[order[::-1]]
    return ReferencePath(path, float(dist[1]), r)
