"""Whether the path ahead of the robot crosses a static obstacle, checking only what changed.

The controller asks every step. Between two plans the path is fixed and the part ahead only
shrinks, so an obstacle once found clear of it stays clear; only obstacles not seen at the last
check (new, moved or resized ones) are tested, and of those only the ones whose bounding circle
reaches the box around the remaining path. All in the map frame [m].
"""

from __future__ import annotations

import numpy as np

from .obstacles import FloatArray, ObstacleSet, min_pseudo_distance


def static_rows(obs: ObstacleSet) -> FloatArray:
    """(K, 7) the static description of each obstacle: centre, semi-axes, exponents, yaw."""
    return np.concatenate([obs.center, obs.semi_axes, obs.exponents, obs.yaw[:, None]], axis=1)


def crosses(points: FloatArray, obstacles: ObstacleSet, inflation: float) -> tuple[bool, int]:
    """Whether any of `obstacles` (true size), inflated by `inflation` [m], reaches one of the
    `points` (A, 2); and how many obstacles were tested exactly (those whose bounding circle
    reaches the points' box)."""
    if len(points) == 0 or len(obstacles) == 0:
        return False, 0
    lo, hi = points.min(axis=0), points.max(axis=0)
    reach = obstacles.bounding_radius + inflation * 1.01 + 1e-6
    gap = np.maximum(np.maximum(lo - obstacles.center, obstacles.center - hi), 0.0)
    close = np.flatnonzero(np.hypot(gap[:, 0], gap[:, 1]) <= reach)
    if len(close) == 0:
        return False, 0
    exact = obstacles.subset(close).inflated(inflation)
    return float(min_pseudo_distance(points, exact).min()) < 0.0, len(close)


class BlockedCheck:
    """inflation [m]: what obstacles grow by for the body circles (robot.inflation)."""

    def __init__(self, inflation: float):
        self.inflation = float(inflation)
        self.reset()

    def reset(self) -> None:
        """A new path: nothing is known clear of it."""
        self._clear_rows: FloatArray | None = None
        self._clear_keys: set[bytes] = set()
        self.checked = 0  # obstacles tested by the last call (for diagnostics and tests)

    def path_free(self, ahead: FloatArray, static: ObstacleSet) -> bool:
        """True if no obstacle of `static` (true size, not moving) reaches the points `ahead` (A, 2)."""
        self.checked = 0
        if len(static) == 0 or len(ahead) == 0:
            return True
        rows = static_rows(static)
        known = self._clear_rows
        if known is not None and known.shape == rows.shape and np.array_equal(known, rows):
            return True  # the same obstacles as at the last check, all clear of the path
        if known is None:
            fresh = np.arange(len(static))
        else:
            if not self._clear_keys:
                self._clear_keys = {r.tobytes() for r in known}
            fresh = np.array([i for i, r in enumerate(rows) if r.tobytes() not in self._clear_keys], dtype=np.intp)
        if len(fresh):
            blocked, self.checked = crosses(ahead, static.subset(fresh), self.inflation)
            if blocked:
                return False
        self._clear_rows = rows
        self._clear_keys = set()
        return True
