"""True geometry of the world: obstacle shapes, the robot footprint, ray casting, clearances.

Everything is 2-D in the world (map) frame, REP-103: metres, radians, yaw counter-clockwise.
Shapes are stored in a local frame centred on their reference point (the centre of a circle or a
superquadric, the area centroid of a polygon); moving shapes translate rigidly with that point.

Accuracy: circles are exact everywhere (analytic distance and ray intersection). Superquadrics are
a dense polygon inscribed in the true curve (`SUPERQUADRIC_VERTICES` vertices; the chord error is
below 1 mm for the obstacle sizes of the shipped scenarios). Polygons are exact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

SUPERQUADRIC_VERTICES = 256
CIRCLE_OUTLINE_VERTICES = 64


def superquadric_outline(
    semi_axes: ArrayLike, exponents: ArrayLike, yaw: float = 0.0, vertices: int = SUPERQUADRIC_VERTICES
) -> FloatArray:
    """Points on |x'/h1|^(2m) + |y'/h2|^(2n) = 1, rotated by yaw, centred on the origin: (vertices, 2) [m].

    Parametrised as x' = h1 sgn(cos s)|cos s|^(1/m), y' = h2 sgn(sin s)|sin s|^(1/n), which is exact on
    the curve; counter-clockwise, not repeated at the end.
    """
    h1, h2 = (float(a) for a in np.asarray(semi_axes, dtype=float))
    m, n = (float(e) for e in np.asarray(exponents, dtype=float))
    s = np.linspace(0.0, 2.0 * np.pi, vertices, endpoint=False)
    c, si = np.cos(s), np.sin(s)
    xl = h1 * np.sign(c) * np.abs(c) ** (1.0 / m)
    yl = h2 * np.sign(si) * np.abs(si) ** (1.0 / n)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.stack([cy * xl - sy * yl, sy * xl + cy * yl], axis=1)


def footprint_corners(pose: ArrayLike, length: float, width: float) -> FloatArray:
    """Corners (4, 2) [m] of the robot's rectangle centred on pose (x, y, yaw), counter-clockwise."""
    p = np.asarray(pose, dtype=float)
    hl, hw = 0.5 * length, 0.5 * width
    local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
    c, s = math.cos(p[2]), math.sin(p[2])
    rot = np.array([[c, -s], [s, c]])
    return local @ rot.T + p[:2]


def point_to_rectangle_distance(points: ArrayLike, pose: ArrayLike, length: float, width: float) -> FloatArray:
    """Signed distance (K,) [m] from points (K, 2) to the footprint rectangle: < 0 inside (penetration)."""
    p = np.asarray(pose, dtype=float)
    q = np.asarray(points, dtype=float).reshape(-1, 2) - p[:2]
    c, s = math.cos(p[2]), math.sin(p[2])
    qx = np.abs(c * q[:, 0] + s * q[:, 1]) - 0.5 * length
    qy = np.abs(-s * q[:, 0] + c * q[:, 1]) - 0.5 * width
    outside = np.hypot(np.maximum(qx, 0.0), np.maximum(qy, 0.0))
    inside = np.minimum(np.maximum(qx, qy), 0.0)
    return outside + inside


@dataclass(frozen=True)
class Shape:
    """One obstacle's true shape in its local frame (reference point at the origin).

    kind: "circle" | "superquadric" | "polygon". radius: circle radius [m] (0 for others).
    local_outline: (M, 2) counter-clockwise outline around the origin [m], not closed.
    bounding_radius: distance from the origin to the farthest outline point [m].
    """

    kind: str
    local_outline: FloatArray
    radius: float = 0.0
    semi_axes: tuple[float, float] = (0.0, 0.0)
    exponents: tuple[float, float] = (1.0, 1.0)
    yaw: float = 0.0
    local_geometry: shapely.Polygon = field(init=False, repr=False, compare=False)
    bounding_radius: float = field(init=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "local_geometry", shapely.Polygon(self.local_outline))
        shapely.prepare(self.local_geometry)
        r = float(np.max(np.hypot(self.local_outline[:, 0], self.local_outline[:, 1])))
        object.__setattr__(self, "bounding_radius", max(r, self.radius))

    @staticmethod
    def circle(radius: float) -> Shape:
        s = np.linspace(0.0, 2.0 * np.pi, CIRCLE_OUTLINE_VERTICES, endpoint=False)
        outline = radius * np.stack([np.cos(s), np.sin(s)], axis=1)
        return Shape("circle", outline, radius=float(radius))

    @staticmethod
    def superquadric(semi_axes: ArrayLike, exponents: ArrayLike, yaw: float = 0.0) -> Shape:
        h = tuple(float(a) for a in np.asarray(semi_axes, dtype=float))
        e = tuple(float(a) for a in np.asarray(exponents, dtype=float))
        outline = superquadric_outline(h, e, yaw)
        return Shape("superquadric", outline, semi_axes=h, exponents=e, yaw=float(yaw))  # type: ignore[arg-type]

    @staticmethod
    def polygon(local_vertices: ArrayLike) -> Shape:
        v = np.asarray(local_vertices, dtype=float)
        ring = shapely.LinearRing(v)
        if not ring.is_ccw:
            v = v[::-1]
        return Shape("polygon", v.copy())

    def outline_at(self, reference: ArrayLike) -> FloatArray:
        """Closed outline (M + 1, 2) [m] with the reference point at `reference`; last row = first row."""
        pts = self.local_outline + np.asarray(reference, dtype=float)
        return np.vstack([pts, pts[:1]])

    def geometry_at(self, reference: ArrayLike) -> shapely.Polygon:
        r = np.asarray(reference, dtype=float)
        return shapely.transform(self.local_geometry, lambda xy: xy + r)


def polygon_centroid(vertices: ArrayLike) -> FloatArray:
    """Area centroid (2,) [m] of a simple polygon given by its vertices (V, 2)."""
    c = shapely.Polygon(np.asarray(vertices, dtype=float)).centroid
    return np.array([c.x, c.y])


def ray_segment_hits(
    origins: FloatArray, directions: FloatArray, seg_a: FloatArray, seg_b: FloatArray
) -> FloatArray:
    """Distance along each ray to the nearest segment it crosses: (N,), inf when none.

    origins, directions: (N, 2), directions unit length; seg_a, seg_b: (S, 2) segment end points.
    """
    if seg_a.shape[0] == 0 or origins.shape[0] == 0:
        return np.full(origins.shape[0], np.inf)
    e = seg_b - seg_a  # (S, 2)
    ao = seg_a[None, :, :] - origins[:, None, :]  # (N, S, 2)
    dx, dy = directions[:, 0:1], directions[:, 1:2]
    denom = dx * e[None, :, 1] - dy * e[None, :, 0]  # cross(d, e): (N, S)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (ao[..., 0] * e[None, :, 1] - ao[..., 1] * e[None, :, 0]) / denom
        u = (ao[..., 0] * dy - ao[..., 1] * dx) / denom
    ok = (np.abs(denom) > 1e-12) & (s >= 0.0) & (u >= 0.0) & (u <= 1.0)
    return np.where(ok, s, np.inf).min(axis=1)


def ray_circle_hits(origins: FloatArray, directions: FloatArray, centres: FloatArray, radii: FloatArray) -> FloatArray:
    """Distance along each ray to the first circle boundary ahead: (N,), inf when none.

    A ray starting inside a circle hits at 0 (the sensor is inside an obstacle).
    """
    if centres.shape[0] == 0 or origins.shape[0] == 0:
        return np.full(origins.shape[0], np.inf)
    oc = origins[:, None, :] - centres[None, :, :]  # (N, C, 2)
    b = np.einsum("nck,nk->nc", oc, directions)
    c = np.einsum("nck,nck->nc", oc, oc) - radii[None, :] ** 2
    disc = b * b - c
    with np.errstate(invalid="ignore"):
        root = np.sqrt(np.where(disc >= 0.0, disc, np.nan))
    near = -b - root
    hit = np.where(c <= 0.0, 0.0, np.where((disc >= 0.0) & (near >= 0.0), near, np.inf))
    return np.nan_to_num(hit, nan=np.inf).min(axis=1)


def box_segments(width: float, height: float) -> tuple[FloatArray, FloatArray]:
    """The four sides of [0, width] x [0, height] as segment end points (4, 2), (4, 2)."""
    corners = np.array([[0.0, 0.0], [width, 0.0], [width, height], [0.0, height]])
    return corners, np.roll(corners, -1, axis=0)
