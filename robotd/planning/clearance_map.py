"""A raster of the minimum pseudo distance H over a rectangle, for fast path fitness.

The global planner scores thousands of candidate paths per iteration; sampling H on a grid once
per plan and interpolating bilinearly is far cheaper than evaluating every obstacle at every path
sample. Values are capped at `cap` (only small H matters to the fitness), so each obstacle is
evaluated only inside a box around it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.ndimage import map_coordinates

from .obstacles import FloatArray, ObstacleSet, pseudo_distance


@dataclass(frozen=True)
class ClearanceMap:
    """H sampled at origin + resolution * (ix, iy); values (ny, nx)."""

    origin: FloatArray
    resolution: float
    values: FloatArray
    cap: float

    def lookup(self, points: ArrayLike) -> FloatArray:
        """Bilinear H at points (..., 2); beyond the raster H blends to -1 (outside is a wall)."""
        p = np.asarray(points, dtype=float)
        rows = (p[..., 1].ravel() - self.origin[1]) / self.resolution
        cols = (p[..., 0].ravel() - self.origin[0]) / self.resolution
        grid = np.stack([rows, cols])
        h = map_coordinates(self.values, grid, order=1, mode="constant", cval=-1.0, prefilter=False)
        return h.reshape(p.shape[:-1])


def build_clearance_map(
    obstacles: ObstacleSet,
    lower: ArrayLike,
    upper: ArrayLike,
    resolution: float,
    cap: float = 2.0,
) -> ClearanceMap:
    """Rasterise H = min_k D_k over [lower, upper] (obstacles already inflated) at `resolution` [m]."""
    lo = np.asarray(lower, dtype=float)
    hi = np.asarray(upper, dtype=float)
    nx = int(np.ceil((hi[0] - lo[0]) / resolution)) + 1
    ny = int(np.ceil((hi[1] - lo[1]) / resolution)) + 1
    values = np.full((ny, nx), cap)
    xs = lo[0] + resolution * np.arange(nx)
    ys = lo[1] + resolution * np.arange(ny)
    # D > cap wherever |x'| > h1 (cap+1)^(1/2m) or |y'| > h2 (cap+1)^(1/2n): evaluate each obstacle only
    # inside the world-aligned box around that local rectangle.
    ext = obstacles.semi_axes * (cap + 1.0) ** (1.0 / (2.0 * obstacles.exponents))
    c, s = np.abs(np.cos(obstacles.yaw)), np.abs(np.sin(obstacles.yaw))
    half = np.stack([c * ext[:, 0] + s * ext[:, 1], s * ext[:, 0] + c * ext[:, 1]], axis=1) + resolution
    for k in range(len(obstacles)):
        ctr = obstacles.center[k]
        i0, i1 = np.searchsorted(xs, [ctr[0] - half[k, 0], ctr[0] + half[k, 0]])
        j0, j1 = np.searchsorted(ys, [ctr[1] - half[k, 1], ctr[1] + half[k, 1]])
        if i0 >= i1 or j0 >= j1:
            continue
        gx, gy = np.meshgrid(xs[i0:i1], ys[j0:j1])
        d = pseudo_distance(np.stack([gx, gy], axis=-1), obstacles.subset([k]))[..., 0]
        np.minimum(values[j0:j1, i0:i1], d, out=values[j0:j1, i0:i1])
    return ClearanceMap(origin=lo, resolution=float(resolution), values=np.minimum(values, cap), cap=cap)
