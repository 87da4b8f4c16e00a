"""The wall map: a persistent grid of the static structure the camera saw, as thin rectangles.

The camera's obstacles as circles fit round things; a wall is a cluster of floor contacts that
`fit_circles` splits into pieces whose circles bulge up to their radius into the free space beside
the wall, and with the robot's inflation they close 2 m corridors and 1.2 m doors the route search
must keep open (docs/results.md, "Sensors mode"); a door's jamb or a desk's corner is a whole
cluster whose circle does the same. The wall map keeps the contacts themselves: a sparse grid of
log-odds cells (`resolution` [m]), raised by every cycle's contact in a cell and lowered where the
camera saw free floor over the cell (its visible polygon, shrunk by `carve_margin`), so a wall stays
known after the robot has passed it and a cell an obstacle held for a while is freed when the floor
there is seen again. The occupied cells, each at the mean of its contacts, are reported as thin
rotated rectangles (superquadrics with exponents `exponent`, reaching `pad` beyond the points): each
connected group of cells is split along its principal axis until every
piece is at most `max_thickness` thick. The fit is made per square tile of `tile` metres and kept
until a cell of that tile changes, so a cycle refits only the few tiles the camera changed.

robotd.perception.pipeline feeds it the clusters fit_circles splits (walls, shelf rows) and the whole
ones that touch what is mapped (a door's jamb, a wall's end), unless they are a moving track's; the
tracker still tracks those, position only, and reports them only while they move.

Units and frames: metres, the world (map/odom) frame of REP-105.
"""

from __future__ import annotations

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray
from pydantic import BaseModel, ConfigDict, Field, model_validator

from robotd.planning.obstacles import ObstacleSet

from .clustering import cluster_labels

FloatArray = NDArray[np.float64]

_KEY_OFFSET = 1 << 30  # cell indices are shifted into [0, 2^31) before packing two into one int64


class WallMapParams(BaseModel):
    """Settings of the wall map (every number finite)."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    enabled: bool = Field(True, description="split camera clusters go to the wall map (False: to the tracker, as circles)")
    touch_fraction: float = Field(
        0.25, gt=0, le=1, description="a whole camera cluster with this fraction of its points in or next to occupied "
        "cells touches the mapped structure (a door's jamb, a wall's end) and goes to the wall map too",
    )
    absorb_cells: int = Field(
        3, ge=1, le=1000, description="... or whose circle holds this many occupied cells",
    )
    settle_time: float = Field(
        3.0, gt=0, le=600, description="a whole camera cluster in the open that is not round goes to the wall map once "
        "its track has been reported static, never moving, this long since it was first seen [s] (a desk)",
    )
    resolution: float = Field(0.1, ge=0.02, le=1.0, description="cell size [m]")
    hit: float = Field(0.7, gt=0, le=10, description="log-odds added to a cell holding a contact this cycle")
    miss: float = Field(0.4, ge=0, le=10, description="log-odds taken from a cell the camera saw free this cycle")
    occupied: float = Field(1.2, gt=0, le=50, description="a cell at or above this log-odds is a wall")
    clamp: float = Field(3.0, gt=0, le=50, description="log-odds are kept within +- this (how fast a cell can change)")
    carve_margin: float = Field(
        0.15, ge=0, le=2, description="the camera's free polygon is shrunk by this before it frees cells [m] (its "
        "border runs through the contacts)",
    )
    tile: float = Field(2.0, gt=0, le=100, description="rectangles are fitted per tile of this size [m]")
    pad: float = Field(
        0.05, gt=0, le=1, description="a rectangle reaches this far beyond the cell means it covers [m] (at least half "
        "the resolution: the rectangles of neighbouring tiles then overlap)",
    )
    max_thickness: float = Field(
        0.2, gt=0, le=5, description="a rectangle is at most this thick [m] (more than twice pad; a thicker group "
        "is split: a corner of two walls as one diagonal rectangle would bulge into the free side)",
    )
    exponent: float = Field(10.0, ge=10, le=50, description="superquadric exponent of the rectangles (>= 10: pad "
                            "then keeps the covered contacts inside their rounded corners)")
    max_cells: int = Field(200_000, ge=100, le=10_000_000, description="cells kept at most (the least certain go first)")

    @model_validator(mode="after")
    def _pad_closes_cells(self) -> WallMapParams:
        if self.pad < 0.5 * self.resolution:
            raise ValueError(f"walls.pad ({self.pad}) must be at least half of walls.resolution ({self.resolution})")
        if self.max_thickness <= 2.0 * self.pad:
            raise ValueError(f"walls.max_thickness ({self.max_thickness}) must exceed twice walls.pad ({self.pad})")
        return self


class WallMap:
    """Sparse log-odds grid of wall contacts; `obstacles()` gives its occupied cells as rectangles."""

    def __init__(self, params: WallMapParams | None = None, safety_margin: float = 0.0) -> None:
        self.params = params or WallMapParams()
        self.safety_margin = float(safety_margin)
        self.stats: dict[str, int] = {"cycles": 0, "contacts": 0, "freed_cells": 0, "rebuilds": 0, "dropped_cells": 0}
        self.reset()

    def reset(self) -> None:
        """Forget every cell (e.g. after the robot was relocalised)."""
        self._keys = np.zeros(0, dtype=np.int64)  # sorted
        self._logodds = np.zeros(0)
        self._sum = np.zeros((0, 2))  # of the contacts in each cell [m]: their mean places the wall in it
        self._count = np.zeros(0)
        self._occupied_keys = np.zeros(0, dtype=np.int64)
        self._tiles: dict[tuple[int, int], tuple[FloatArray, FloatArray, FloatArray]] = {}
        self._obstacles = ObstacleSet.empty()

    def __len__(self) -> int:
        return int(self._keys.size)

    def update(self, contacts: ArrayLike, free_polygon: ArrayLike | None) -> ObstacleSet:
        """One camera cycle: contacts (N, 2) [m] of walls seen this cycle (world frame; non-finite
        rows dropped); free_polygon (V, 2) [m]: the floor the camera saw free (None: none).
        Returns `obstacles()`."""
        pr = self.params
        self.stats["cycles"] += 1
        if free_polygon is not None:
            self._carve(free_polygon)
        c = np.asarray(contacts, dtype=float).reshape(-1, 2)
        c = c[np.isfinite(c).all(axis=1)]
        if c.shape[0]:
            self.stats["contacts"] += int(c.shape[0])
            keys, inverse = np.unique(self._key(c), return_inverse=True)
            sums = np.zeros((keys.size, 2))
            np.add.at(sums, inverse, c)
            self._add(keys, pr.hit, sums, np.bincount(inverse, minlength=keys.size).astype(float))
        return self.obstacles()

    def on_walls(self, points: ArrayLike) -> NDArray[np.bool_]:
        """(N,) True where a point [m] lies in or next to (8-neighbourhood) an occupied cell."""
        pr = self.params
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        occupied = self._keys[self._logodds >= pr.occupied]
        out = np.zeros(p.shape[0], dtype=bool)
        if occupied.size == 0 or p.shape[0] == 0:
            return out
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                keys = self._key(p + np.array([dx, dy]) * pr.resolution)
                out |= occupied[np.minimum(np.searchsorted(occupied, keys), occupied.size - 1)] == keys
        return out

    def cells_within(self, centres: ArrayLike, radii: ArrayLike) -> NDArray[np.int64]:
        """(K,) how many occupied cells' centres lie inside each circle (centres (K, 2), radii (K,) [m])."""
        c = np.asarray(centres, dtype=float).reshape(-1, 2)
        r = np.asarray(radii, dtype=float).reshape(-1)
        cells = self.occupied_cells()
        if cells.shape[0] == 0 or c.shape[0] == 0:
            return np.zeros(c.shape[0], dtype=np.int64)
        d = np.hypot(cells[:, None, 0] - c[None, :, 0], cells[:, None, 1] - c[None, :, 1])
        return np.asarray((d <= r[None, :]).sum(axis=0), dtype=np.int64)

    def occupied_cells(self) -> FloatArray:
        """(C, 2) centres [m] of the cells at or above the occupied log-odds."""
        return self._centre(self._keys[self._logodds >= self.params.occupied])

    def occupied_points(self) -> FloatArray:
        """(C, 2) the mean contact [m] of each occupied cell (where in the cell the wall is)."""
        occupied = self._logodds >= self.params.occupied
        return np.asarray(self._sum[occupied] / self._count[occupied, None], dtype=float)

    def obstacles(self) -> ObstacleSet:
        """The occupied cells as static rectangles (superquadrics), the safety margin added."""
        pr = self.params
        keys = self._keys[self._logodds >= pr.occupied]
        if keys.shape == self._occupied_keys.shape and np.array_equal(keys, self._occupied_keys):
            return self._obstacles
        changed = np.setxor1d(keys, self._occupied_keys, assume_unique=True)
        self._occupied_keys = keys
        self.stats["rebuilds"] += 1
        points = self.occupied_points()
        tile_of = np.floor(self._centre(keys) / pr.tile).astype(np.int64)
        for ti, tj in {(int(a), int(b)) for a, b in np.floor(self._centre(changed) / pr.tile).astype(np.int64)}:
            inside = (tile_of[:, 0] == ti) & (tile_of[:, 1] == tj)
            if inside.any():
                self._tiles[(ti, tj)] = fit_rectangles(points[inside], 2.5 * pr.resolution, pr.max_thickness, pr.pad)
            else:
                self._tiles.pop((ti, tj), None)
        parts = [r for r in self._tiles.values() if r[0].shape[0]]
        if not parts:
            self._obstacles = ObstacleSet.empty()
        else:
            centre, half, yaw = (np.concatenate([r[i] for r in parts]) for i in range(3))
            e = np.full((centre.shape[0], 2), pr.exponent)
            self._obstacles = ObstacleSet.superquadrics(centre, half + self.safety_margin, e, yaw)
        return self._obstacles

    # ---------------------------------------------------------------- cells
    def _key(self, xy: FloatArray) -> NDArray[np.int64]:
        ij = np.floor(xy / self.params.resolution).astype(np.int64) + _KEY_OFFSET
        ij = np.clip(ij, 0, 2 * _KEY_OFFSET - 1)
        return np.asarray((ij[:, 0] << 31) | ij[:, 1], dtype=np.int64)

    def _centre(self, keys: NDArray[np.int64]) -> FloatArray:
        i = (keys >> 31) - _KEY_OFFSET
        j = (keys & ((1 << 31) - 1)) - _KEY_OFFSET
        return (np.stack([i, j], axis=1).astype(float) + 0.5) * self.params.resolution

    def _add(self, keys: NDArray[np.int64], amount: float, sums: FloatArray, counts: FloatArray) -> None:
        """Cells keys (sorted, unique) hit this cycle by counts contacts summing to sums [m]."""
        pr = self.params
        pos = np.searchsorted(self._keys, keys)
        known = (pos < self._keys.size) & (self._keys[np.minimum(pos, self._keys.size - 1)] == keys) \
            if self._keys.size else np.zeros(keys.size, dtype=bool)
        at = pos[known]
        self._logodds[at] = np.minimum(self._logodds[at] + amount, pr.clamp)
        self._sum[at] += sums[known]
        self._count[at] += counts[known]
        new = ~known
        if new.any():
            keys_all = np.concatenate([self._keys, keys[new]])
            order = np.argsort(keys_all, kind="stable")
            self._keys = keys_all[order]
            self._logodds = np.concatenate([self._logodds, np.full(int(new.sum()), min(amount, pr.clamp))])[order]
            self._sum = np.concatenate([self._sum, sums[new]])[order]
            self._count = np.concatenate([self._count, counts[new]])[order]
        if self._keys.size > pr.max_cells:
            keep = np.sort(np.argsort(-self._logodds, kind="stable")[: pr.max_cells])
            self.stats["dropped_cells"] += int(self._keys.size - keep.size)
            self._keep(keep)

    def _keep(self, index: NDArray[np.intp] | NDArray[np.bool_]) -> None:
        self._keys, self._logodds = self._keys[index], self._logodds[index]
        self._sum, self._count = self._sum[index], self._count[index]

    def _carve(self, free_polygon: ArrayLike) -> None:
        pr = self.params
        if self._keys.size == 0 or pr.miss == 0:
            return
        v = np.asarray(free_polygon, dtype=float).reshape(-1, 2)
        if v.shape[0] < 3 or not np.isfinite(v).all():
            return
        poly = shapely.make_valid(shapely.Polygon(v)).buffer(-pr.carve_margin, quad_segs=2)
        if poly.is_empty:
            return
        centres = self._centre(self._keys)
        lo, hi = np.asarray(poly.bounds[:2]), np.asarray(poly.bounds[2:])
        near = np.flatnonzero(((centres >= lo) & (centres <= hi)).all(axis=1))
        if near.size == 0:
            return
        free = near[shapely.contains_xy(poly, centres[near, 0], centres[near, 1])]
        if free.size == 0:
            return
        self.stats["freed_cells"] += int(free.size)
        self._logodds[free] -= pr.miss
        gone = self._logodds <= -pr.clamp
        if gone.any():  # certainly free: nothing to remember
            self._keep(~gone)


def fit_rectangles(
    points: ArrayLike, link: float, max_thickness: float, pad: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Points (N, 2) [m] on walls -> rectangles covering every point with pad [m] to spare: centres
    (R, 2) [m], half extents (R, 2) [m] along and across, yaws (R,) [rad]. Points within link [m] of
    each other are one group; a group thicker than max_thickness across its principal axis is cut at
    the median along that axis, and each part's own groups are fitted in turn."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    out: list[tuple[FloatArray, FloatArray, float]] = []
    if p.shape[0]:
        labels = cluster_labels(p, link)
        for k in range(int(labels.max()) + 1):
            _fit_group(p[labels == k], link, max_thickness, pad, out, 0)
    if not out:
        return np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0)
    return (np.array([c for c, _, _ in out]), np.array([h for _, h, _ in out]), np.array([y for _, _, y in out]))


def _fit_group(p: FloatArray, link: float, max_thickness: float, pad: float,
               out: list[tuple[FloatArray, FloatArray, float]], depth: int) -> None:
    mean = p.mean(axis=0)
    q = p - mean
    axis = np.linalg.svd(q, full_matrices=False)[2][0] if p.shape[0] >= 2 else np.array([1.0, 0.0])
    normal = np.array([-axis[1], axis[0]])
    u, w = q @ axis, q @ normal
    if float(np.ptp(w)) + 2 * pad <= max_thickness or p.shape[0] < 3 or depth > 30:
        # with pad on both axes every point stays inside the superquadric's rounded corners too
        # (exponent >= 10, pad >= 3.4 % of the half extent: |u/h1|^2m + |w/h2|^2m <= 1)
        cu, cw = 0.5 * (u.max() + u.min()), 0.5 * (w.max() + w.min())
        half = np.array([0.5 * float(np.ptp(u)) + pad, 0.5 * float(np.ptp(w)) + pad])
        out.append((mean + cu * axis + cw * normal, half, float(np.arctan2(axis[1], axis[0]))))
        return
    order = np.argsort(u, kind="stable")
    half_n = p.shape[0] // 2
    for part in (p[order[:half_n]], p[order[half_n:]]):
        labels = cluster_labels(part, link)
        for k in range(int(labels.max()) + 1):
            _fit_group(part[labels == k], link, max_thickness, pad, out, depth + 1)
