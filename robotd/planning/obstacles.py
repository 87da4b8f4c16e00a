"""Obstacles as 2-D superquadrics and the minimum pseudo distance (paper eqs 11-13).

An obstacle k is the set where

    F_k(p) = |x'/h1|^(2m) + |y'/h2|^(2n) <= 1,   (x', y') = R(-yaw_k) (p - c_k(t)),

with centre c_k(t) = c_k + v_k t (moving obstacles), semi-axes h1, h2 > 0 and exponents m, n >= 1.
A circle of radius R is the case h1 = h2 = R, m = n = 1, and then D = |p - c|^2 / R^2 - 1 is the
paper's eq 12 exactly. The pseudo distance is D = F - 1: negative inside, zero on the surface,
positive outside. F is convex for m, n >= 1, so D(p + δ) >= D(p) + ∇D(p)·δ, which the safety
filter relies on.

Everything is in one frame (map or odom, REP-105) in metres; angles in radians.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

# |x'/h| beyond this is clipped before the power: keeps |x|^(2m) finite for any exponent we accept.
_RATIO_CLIP = 1e3


@dataclass(frozen=True)
class ObstacleSet:
    """K obstacles as arrays; every field has K rows.

    center: (K, 2) [m] at time t = 0 of the observation; semi_axes: (K, 2) [m];
    exponents: (K, 2) (m, n) >= 1; yaw: (K,) [rad]; velocity: (K, 2) [m/s].
    """

    center: FloatArray
    semi_axes: FloatArray
    exponents: FloatArray
    yaw: FloatArray
    velocity: FloatArray

    def __post_init__(self) -> None:
        k = self.center.shape[0]
        for name, shape in (
            ("center", (k, 2)),
            ("semi_axes", (k, 2)),
            ("exponents", (k, 2)),
            ("yaw", (k,)),
            ("velocity", (k, 2)),
        ):
            arr = getattr(self, name)
            if arr.shape != shape:
                raise ValueError(f"ObstacleSet.{name} has shape {arr.shape}, expected {shape}")

    # ---------------------------------------------------------------- constructors
    @staticmethod
    def empty() -> ObstacleSet:
        z2 = np.zeros((0, 2))
        return ObstacleSet(z2, z2.copy(), z2.copy(), np.zeros(0), z2.copy())

    @staticmethod
    def circles(center: ArrayLike, radius: ArrayLike, velocity: ArrayLike | None = None) -> ObstacleSet:
        c = np.asarray(center, dtype=float).reshape(-1, 2)
        r = np.broadcast_to(np.asarray(radius, dtype=float), (c.shape[0],))
        v = np.zeros_like(c) if velocity is None else np.asarray(velocity, dtype=float).reshape(-1, 2)
        return ObstacleSet(
            center=c,
            semi_axes=np.stack([r, r], axis=1),
            exponents=np.ones_like(c),
            yaw=np.zeros(c.shape[0]),
            velocity=v,
        )

    @staticmethod
    def superquadrics(
        center: ArrayLike,
        semi_axes: ArrayLike,
        exponents: ArrayLike,
        yaw: ArrayLike = 0.0,
        velocity: ArrayLike | None = None,
    ) -> ObstacleSet:
        c = np.asarray(center, dtype=float).reshape(-1, 2)
        k = c.shape[0]
        h = np.asarray(semi_axes, dtype=float).reshape(k, 2)
        e = np.asarray(exponents, dtype=float).reshape(k, 2)
        if np.any(h <= 0):
            raise ValueError("superquadric semi-axes must be > 0")
        if np.any(e < 1):
            raise ValueError("superquadric exponents m, n must be >= 1")
        y = np.broadcast_to(np.asarray(yaw, dtype=float), (k,)).copy()
        v = np.zeros_like(c) if velocity is None else np.asarray(velocity, dtype=float).reshape(k, 2)
        return ObstacleSet(c, h, e, y, v)

    @staticmethod
    def concat(sets: list[ObstacleSet]) -> ObstacleSet:
        if not sets:
            return ObstacleSet.empty()
        return ObstacleSet(
            *(np.concatenate([getattr(s, f) for s in sets]) for f in ("center", "semi_axes", "exponents", "yaw", "velocity"))
        )

    # ---------------------------------------------------------------- views
    def __len__(self) -> int:
        return int(self.center.shape[0])

    def subset(self, index: ArrayLike) -> ObstacleSet:
        i = np.asarray(index)
        return ObstacleSet(self.center[i], self.semi_axes[i], self.exponents[i], self.yaw[i], self.velocity[i])

    def inflated(self, margin: float) -> ObstacleSet:
        """The set grown to contain each obstacle's Minkowski sum with a disc of radius margin [m]
        (robot radius + safety margin).

        A circle's radius grows by margin: R = r_obs + r_link, eq 12, exact. A superquadric with
        semi-axes h + margin does not in general contain the offset shape (an ellipse's offset is
        rounder at its tips), so its semi-axes are (h + margin) scaled by the smallest λ >= 1 that
        takes every sampled offset point inside: λ = max F'(p)^(1/(2 min(m, n))), with F' the shape
        function of semi-axes h + margin, plus 0.2 % for what lies between the samples.
        """
        if margin <= 0 or len(self) == 0:
            return self
        grown = self.semi_axes + margin
        circle = (self.exponents[:, 0] == 1) & (self.exponents[:, 1] == 1) & (self.semi_axes[:, 0] == self.semi_axes[:, 1])
        for k in np.flatnonzero(~circle):
            grown[k] *= _offset_scale(*self.semi_axes[k], *self.exponents[k], margin)
        return ObstacleSet(self.center, grown, self.exponents, self.yaw, self.velocity)

    def at(self, t: float) -> ObstacleSet:
        """The set with centres moved to time t [s] (constant velocity)."""
        return ObstacleSet(self.center + self.velocity * t, self.semi_axes, self.exponents, self.yaw, self.velocity)

    @cached_property
    def quadratic(self) -> np.ndarray:
        """(K,) True where m = n = 1 (circles and ellipses): D needs squares, not powers."""
        return (self.exponents[:, 0] == 1.0) & (self.exponents[:, 1] == 1.0)

    @cached_property
    def moving(self) -> bool:
        """Whether any obstacle has a velocity (static sets skip the c + v t of every point)."""
        return bool(np.any(self.velocity != 0.0))

    @cached_property
    def by_kind(self) -> tuple[np.ndarray, np.ndarray, ObstacleSet, ObstacleSet]:
        """(iq, ig, quadratic subset, general subset): the split `pseudo_distance` evaluates,
        cached (a rollout evaluation reuses one set for every batch of a control step)."""
        iq, ig = np.flatnonzero(self.quadratic), np.flatnonzero(~self.quadratic)
        return iq, ig, self.subset(iq), self.subset(ig)

    @cached_property
    def rotated(self) -> bool:
        """Whether any obstacle has a yaw (circles have none)."""
        return bool(np.any(self.yaw != 0.0))

    @property
    def bounding_radius(self) -> FloatArray:
        """(K,) radius of a circle around each obstacle's centre that contains it [m]."""
        # |x/h1|^(2m) <= 1 implies |x| <= h1, so the box of semi-axes bounds the shape.
        return np.hypot(self.semi_axes[:, 0], self.semi_axes[:, 1])

    def is_finite(self) -> bool:
        return bool(
            np.all(np.isfinite(self.center))
            and np.all(np.isfinite(self.semi_axes))
            and np.all(np.isfinite(self.exponents))
            and np.all(np.isfinite(self.yaw))
            and np.all(np.isfinite(self.velocity))
        )


@lru_cache(maxsize=4096)
def _offset_scale(h1: float, h2: float, m: float, n: float, margin: float) -> float:
    """λ of one superquadric (cached: static obstacles are inflated every control step)."""
    return float(_superquadric_offset_scale(np.array([[h1, h2]]), np.array([[m, n]]), margin)[0])


def _superquadric_offset_scale(h: FloatArray, e: FloatArray, margin: float, samples: int = 256) -> FloatArray:
    """(K,) λ >= 1 such that semi-axes λ (h + margin) contain the margin-offset of each shape."""
    t = np.linspace(0.0, 2.0 * np.pi, samples, endpoint=False)
    c, s = np.cos(t), np.sin(t)
    m, n = e[:, 0:1], e[:, 1:2]
    # surface points in the obstacle frame and the outward normals (the gradient of F)
    x = h[:, 0:1] * np.sign(c) * np.abs(c) ** (1.0 / m)
    y = h[:, 1:2] * np.sign(s) * np.abs(s) ** (1.0 / n)
    gx = 2 * m * np.abs(x / h[:, 0:1]) ** (2 * m - 1) * np.sign(x) / h[:, 0:1]
    gy = 2 * n * np.abs(y / h[:, 1:2]) ** (2 * n - 1) * np.sign(y) / h[:, 1:2]
    norm = np.maximum(np.hypot(gx, gy), 1e-300)
    ox = x + margin * gx / norm
    oy = y + margin * gy / norm
    g = h + margin
    f = np.abs(ox / g[:, 0:1]) ** (2 * m) + np.abs(oy / g[:, 1:2]) ** (2 * n)
    lam = np.maximum(f.max(axis=1), 1.0) ** (1.0 / (2.0 * np.minimum(m, n)[:, 0]))
    return lam * 1.002


def _local_ratios(points: FloatArray, obs: ObstacleSet, times: FloatArray | None):
    """Points in each obstacle's frame divided by the semi-axes: (..., K) each, plus cos/sin of yaw."""
    cx, cy = obs.center[:, 0], obs.center[:, 1]
    if times is not None and (obs.moving or np.broadcast_shapes(times.shape, points.shape[:-1]) != points.shape[:-1]):
        # times broadcast to points[..., 0] -> centres (..., K)
        tk = times[..., None]
        cx, cy = cx + obs.velocity[:, 0] * tk, cy + obs.velocity[:, 1] * tk
    # each coordinate on its own: (..., K) arrays, no (..., K, 2) temporary
    rx = points[..., 0, None] - cx
    ry = points[..., 1, None] - cy
    if not obs.rotated:
        cos, sin = np.ones(len(obs)), np.zeros(len(obs))
        xl, yl = rx, ry
    else:
        cos, sin = np.cos(obs.yaw), np.sin(obs.yaw)
        xl = cos * rx + sin * ry
        yl = cos * ry - sin * rx
    # divided and clipped in place (xl, yl are fresh arrays): the values of np.clip, no temporaries
    u = np.divide(xl, obs.semi_axes[:, 0], out=xl)
    w = np.divide(yl, obs.semi_axes[:, 1], out=yl)
    for r in (u, w):
        np.maximum(r, -_RATIO_CLIP, out=r)
        np.minimum(r, _RATIO_CLIP, out=r)
    return u, w, cos, sin


def _by_kind(points: FloatArray, obs: ObstacleSet, times: FloatArray | None, fn, axes: tuple[int, ...]):
    """Evaluate fn separately on the quadratic obstacles (m = n = 1: squares, no powers) and on the
    others, and put the obstacle columns back in set order. axes: the obstacle axis of each output."""
    iq, ig, sq, sg = obs.by_kind
    if len(ig) == 0 or len(iq) == 0:
        return fn(points, obs, times, len(ig) == 0)
    a = fn(points, sq, times, True)
    b = fn(points, sg, times, False)
    if len(axes) == 1:
        return _merge_columns(a, b, iq, ig, axes[0])
    return tuple(_merge_columns(x, y, iq, ig, ax) for x, y, ax in zip(a, b, axes, strict=True))


def _merge_columns(x: FloatArray, y: FloatArray, iq: np.ndarray, ig: np.ndarray, axis: int) -> FloatArray:
    """Interleave x (columns iq) and y (columns ig) along axis into one array."""
    shape = list(x.shape)
    shape[axis] = len(iq) + len(ig)
    z = np.empty(shape)
    index: list = [slice(None)] * x.ndim
    index[axis] = iq
    z[tuple(index)] = x
    index[axis] = ig
    z[tuple(index)] = y
    return z


def _pseudo_distance(points: FloatArray, obs: ObstacleSet, times: FloatArray | None, quadratic: bool) -> FloatArray:
    u, w, _, _ = _local_ratios(points, obs, times)
    if quadratic:
        return u * u + w * w - 1.0
    return np.abs(u) ** (2.0 * obs.exponents[:, 0]) + np.abs(w) ** (2.0 * obs.exponents[:, 1]) - 1.0


def _pseudo_distance_and_gradient(points: FloatArray, obs: ObstacleSet, times: FloatArray | None, quadratic: bool):
    u, w, cos, sin = _local_ratios(points, obs, times)
    if quadratic:
        d = u * u + w * w - 1.0
        gx = 2.0 * u / obs.semi_axes[:, 0]
        gy = 2.0 * w / obs.semi_axes[:, 1]
    else:
        m2 = 2.0 * obs.exponents[:, 0]
        n2 = 2.0 * obs.exponents[:, 1]
        au, aw = np.abs(u), np.abs(w)
        pu, pw = au ** (m2 - 1.0), aw ** (n2 - 1.0)
        d = pu * au + pw * aw - 1.0
        # d|u|^(2m)/dx' = 2m |u|^(2m-1) sign(u) / h1
        gx = m2 * pu * np.sign(u) / obs.semi_axes[:, 0]
        gy = n2 * pw * np.sign(w) / obs.semi_axes[:, 1]
    # back to the world frame: ∇_p = R(yaw) ∇_local
    grad = np.stack([cos * gx - sin * gy, sin * gx + cos * gy], axis=-1)
    return d, grad


def pseudo_distance(points: ArrayLike, obs: ObstacleSet, times: ArrayLike | None = None) -> FloatArray:
    """Pseudo distance D of every point to every obstacle: shape (..., K).

    points: (..., 2) [m]. times: optional, broadcastable to points[..., 0] [s]; obstacles are moved
    to c + v t for each point's time (moving obstacles along a rollout).
    """
    p = np.asarray(points, dtype=float)
    t = None if times is None else np.asarray(times, dtype=float)
    return _by_kind(p, obs, t, _pseudo_distance, (-1,))


def pseudo_distance_and_gradient(
    points: ArrayLike, obs: ObstacleSet, times: ArrayLike | None = None
) -> tuple[FloatArray, FloatArray]:
    """D (..., K) and its gradient with respect to the point, ∇D (..., K, 2) [1/m]."""
    p = np.asarray(points, dtype=float)
    t = None if times is None else np.asarray(times, dtype=float)
    return _by_kind(p, obs, t, _pseudo_distance_and_gradient, (-1, -2))


def min_pseudo_distance(points: ArrayLike, obs: ObstacleSet, times: ArrayLike | None = None) -> FloatArray:
    """H = min over obstacles of D, shape (...,) (eq 13). +inf with no obstacles."""
    p = np.asarray(points, dtype=float)
    if len(obs) == 0:
        return np.full(p.shape[:-1], np.inf)
    t = None if times is None else np.asarray(times, dtype=float)
    iq, ig, sq, sg = obs.by_kind
    if len(ig) == 0 or len(iq) == 0:
        return _pseudo_distance(p, obs, t, len(ig) == 0).min(axis=-1)
    # the minimum of each kind's minimum: no interleaving of the two kinds' columns
    return np.minimum(_pseudo_distance(p, sq, t, True).min(axis=-1), _pseudo_distance(p, sg, t, False).min(axis=-1))


def near(obs: ObstacleSet, point: ArrayLike, radius: float, horizon: float = 0.0) -> ObstacleSet:
    """The obstacles that come within radius [m] of point within horizon [s].

    Distance is measured to each obstacle's bounding box in its own frame (|x'| <= h1, |y'| <= h2
    contains the shape), so long walls far away are left out; a moving obstacle's reach grows by
    its speed times the horizon.
    """
    if len(obs) == 0:
        return obs
    p = np.asarray(point, dtype=float)[:2]
    rel = p - obs.center
    cos, sin = np.cos(obs.yaw), np.sin(obs.yaw)
    xl = np.abs(cos * rel[:, 0] + sin * rel[:, 1]) - obs.semi_axes[:, 0]
    yl = np.abs(-sin * rel[:, 0] + cos * rel[:, 1]) - obs.semi_axes[:, 1]
    gap = np.hypot(np.maximum(xl, 0.0), np.maximum(yl, 0.0))
    reach = radius + np.hypot(obs.velocity[:, 0], obs.velocity[:, 1]) * horizon
    return obs.subset(np.flatnonzero(gap <= reach))
