"""Ultrasonic ranges -> obstacle points and free space, in the world frame. Pure numpy, no I/O.

An ultrasonic sensor reports the nearest echo anywhere in its beam cone, not a direction. So a
range r becomes an arc of points at distance r spanning the cone (the obstacle touches the arc
somewhere), and everything in the cone well inside the arc is free space: nothing was there, or
it would have answered first.

Range semantics (what `UltrasonicDriver.ranges()` returns): a finite value in [min_range,
max_range] is an echo [m]; +inf means nothing within max_range (no points, the whole cone up to
max_range is free); nan means no information (stale, never heard, blind zone: no points, no free
space). Frames: mount poses in base_link, robot pose and results in the world (map/odom) frame,
REP-103; metres and radians.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robotd.description import UltrasonicMount

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class UltrasonicArray:
    """S sensors: names, mounts (S, 3) x, y, yaw in base_link [m, rad], half-angles (S,) [rad],
    min_range and max_range (S,) [m]."""

    names: tuple[str, ...]
    mounts: FloatArray
    half_angles: FloatArray
    min_range: FloatArray
    max_range: FloatArray

    @staticmethod
    def from_configs(sensors: Sequence[UltrasonicMount]) -> UltrasonicArray:
        """Raises ValueError for a non-finite mount, cone or range (a NaN mount would silently
        blind the sensor: every comparison with it is False)."""
        for s in sensors:
            values = (s.mount.x, s.mount.y, s.mount.yaw, s.cone_half_angle, s.min_range, s.max_range)
            if not all(math.isfinite(v) for v in values):
                raise ValueError(f"ultrasonic sensor {s.name!r}: mount, cone and range must be finite, got {values}")
        return UltrasonicArray(
            names=tuple(s.name for s in sensors),
            mounts=np.array([[s.mount.x, s.mount.y, s.mount.yaw] for s in sensors], dtype=float).reshape(-1, 3),
            half_angles=np.array([s.cone_half_angle for s in sensors], dtype=float),
            min_range=np.array([s.min_range for s in sensors], dtype=float),
            max_range=np.array([s.max_range for s in sensors], dtype=float),
        )

    def __len__(self) -> int:
        return len(self.names)

    def ranges_from(self, readings: Mapping[str, float]) -> tuple[FloatArray, list[str]]:
        """(S,) ranges in sensor order from a name -> range mapping (missing or unusable: nan),
        and the names in the mapping that are not sensors of this array."""
        out = np.full(len(self.names), np.nan)
        for i, name in enumerate(self.names):
            value = readings.get(name, math.nan)
            try:
                out[i] = float(value)
            except (TypeError, ValueError):
                out[i] = math.nan
        unknown = [n for n in readings if n not in self.names]
        return out, unknown

    def sensor_poses(self, pose: ArrayLike) -> FloatArray:
        """(S, 3) x, y, yaw of every sensor in the world frame for the robot pose (3,)."""
        x, y, yaw = np.asarray(pose, dtype=float)[:3]
        c, s = math.cos(yaw), math.sin(yaw)
        mx, my, myaw = self.mounts.T
        return np.stack([x + c * mx - s * my, y + s * mx + c * my, yaw + myaw], axis=1)

    def echoes(self, ranges: ArrayLike) -> BoolArray:
        """(S,) True where the range is an echo inside [min_range, max_range]."""
        r = np.asarray(ranges, dtype=float)
        with np.errstate(invalid="ignore"):
            return np.isfinite(r) & (r >= self.min_range) & (r <= self.max_range)


def beam_points(
    array: UltrasonicArray, ranges: ArrayLike, pose: ArrayLike, points_per_beam: int = 9
) -> tuple[FloatArray, IntArray]:
    """Obstacle points: for every echo, points_per_beam points on the arc at the measured range
    spanning the cone, evenly in angle. Returns (P, 2) world-frame points [m] and (P,) the index
    of the sensor each point came from. No points for inf / nan / out-of-limits ranges."""
    r = np.asarray(ranges, dtype=float)
    hit = np.flatnonzero(array.echoes(r))
    if hit.size == 0:
        return np.zeros((0, 2)), np.zeros(0, dtype=np.intp)
    poses = array.sensor_poses(pose)[hit]
    spread = np.linspace(-1.0, 1.0, points_per_beam) if points_per_beam > 1 else np.zeros(1)
    angles = poses[:, 2:3] + array.half_angles[hit, None] * spread[None, :]  # (H, n)
    rr = r[hit, None]
    pts = np.stack([poses[:, 0:1] + rr * np.cos(angles), poses[:, 1:2] + rr * np.sin(angles)], axis=-1)
    return pts.reshape(-1, 2), np.repeat(hit, spread.size)


def free_space_limits(array: UltrasonicArray, ranges: ArrayLike, margin: float) -> FloatArray:
    """(S,) how far each cone is known to be empty [m]: r cos(half) - margin for an echo at r (the
    arc's chord, so a circle fitted to the arc itself is never inside), max_range - margin for
    nothing in range, -inf (nothing known) for nan or out-of-limits values."""
    r = np.asarray(ranges, dtype=float)
    echo = array.echoes(r)
    limit = np.full(r.shape, -np.inf)
    limit[echo] = r[echo] * np.cos(array.half_angles[echo]) - margin
    none = np.isposinf(r)
    limit[none] = array.max_range[none] - margin
    return limit


def beam_free_by_sensor(
    array: UltrasonicArray, ranges: ArrayLike, pose: ArrayLike, points: ArrayLike, margin: float = 0.15
) -> BoolArray:
    """(N, S) True where sensor s's beam shows world-frame point n [m] to be empty: inside its
    cone, beyond its min_range, and short of `free_space_limits`."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    out = np.zeros((p.shape[0], len(array)), dtype=bool)
    if p.shape[0] == 0 or len(array) == 0:
        return out
    limit = free_space_limits(array, ranges, margin)
    known = np.isfinite(limit)
    if not known.any():
        return out
    poses = array.sensor_poses(pose)[known]
    rel = p[:, None, :] - poses[None, :, :2]  # (N, S', 2)
    rho = np.hypot(rel[..., 0], rel[..., 1])
    bearing = np.arctan2(rel[..., 1], rel[..., 0]) - poses[None, :, 2]
    bearing = (bearing + np.pi) % (2.0 * np.pi) - np.pi
    out[:, known] = (
        (np.abs(bearing) <= array.half_angles[known])
        & (rho >= array.min_range[known])
        & (rho <= limit[known])
    )
    return out


def beam_free(
    array: UltrasonicArray, ranges: ArrayLike, pose: ArrayLike, points: ArrayLike, margin: float = 0.15
) -> BoolArray:
    """(N,) True for world-frame points [m] that some sensor's beam shows to be empty (see
    `beam_free_by_sensor`)."""
    return np.asarray(beam_free_by_sensor(array, ranges, pose, points, margin).any(axis=1), dtype=bool)


def camera_disagreement(
    array: UltrasonicArray,
    ranges: ArrayLike,
    pose: ArrayLike,
    points: ArrayLike,
    tolerance: float,
    min_points: int = 3,
    cone_fraction: float = 0.7,
) -> BoolArray:
    """(S,) True for sensors that missed what the camera located: at least min_points of the
    camera's floor points [m, world frame] lie well inside the cone (cone_fraction of the
    half-angle), beyond min_range and closer than the sensor's answer by more than tolerance
    (an echo) or within max_range - tolerance (nothing in range). nan ranges (no information)
    never disagree."""
    r = np.asarray(ranges, dtype=float)
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    out = np.zeros(len(array), dtype=bool)
    if p.shape[0] == 0 or len(array) == 0:
        return out
    answer = np.where(np.isposinf(r), array.max_range, r)
    known = np.isfinite(answer)
    if not known.any():
        return out
    idx = np.flatnonzero(known)
    poses = array.sensor_poses(pose)[idx]
    rel = p[:, None, :] - poses[None, :, :2]
    rho = np.hypot(rel[..., 0], rel[..., 1])
    bearing = np.arctan2(rel[..., 1], rel[..., 0]) - poses[None, :, 2]
    bearing = (bearing + np.pi) % (2.0 * np.pi) - np.pi
    inside = (
        (np.abs(bearing) <= cone_fraction * array.half_angles[idx])
        & (rho >= array.min_range[idx] + tolerance)
        & (rho < answer[idx] - tolerance)
    )
    out[idx] = inside.sum(axis=0) >= min_points
    return out


def centres_in_cones(
    array: UltrasonicArray,
    ranges: ArrayLike,
    pose: ArrayLike,
    centres: ArrayLike,
    tolerance: float,
    cone_fraction: float = 0.7,
) -> FloatArray:
    """(S,) per sensor the distance [m] to the nearest of the given obstacle centres (world frame)
    that a sensor answering `ranges` missed: centre well inside the cone (cone_fraction of the
    half-angle), beyond min_range + tolerance, and closer than the answer - tolerance (an echo)
    or max_range - tolerance (+inf, nothing in range). An obstacle whose centre lies in the cone
    has its surface between the sensor and that centre, so a healthy sensor echoes at most at
    the centre's distance. nan answers (no information) take +inf: the distance says what a
    sensor would have to miss. inf where no centre qualifies."""
    r = np.asarray(ranges, dtype=float)
    c = np.asarray(centres, dtype=float).reshape(-1, 2)
    out = np.full(len(array), np.inf)
    if c.shape[0] == 0 or len(array) == 0:
        return out
    answer = np.where(np.isfinite(r), r, array.max_range)
    poses = array.sensor_poses(pose)
    rel = c[:, None, :] - poses[None, :, :2]
    rho = np.hypot(rel[..., 0], rel[..., 1])
    bearing = np.arctan2(rel[..., 1], rel[..., 0]) - poses[None, :, 2]
    bearing = (bearing + np.pi) % (2.0 * np.pi) - np.pi
    inside = (
        (np.abs(bearing) <= cone_fraction * array.half_angles)
        & (rho >= array.min_range + tolerance)
        & (rho < answer - tolerance)
    )
    return np.asarray(np.where(inside, rho, np.inf).min(axis=0), dtype=float)


def arcs_explained(
    array: UltrasonicArray, ranges: ArrayLike, pose: ArrayLike, points: ArrayLike, tolerance: float
) -> BoolArray:
    """(S,) True for echoes that some of the given world-frame points [m] account for: a point at
    the measured range (within tolerance) inside the cone (widened by tolerance at that range).
    Used to drop an arc when the camera already located the obstacle that caused it."""
    r = np.asarray(ranges, dtype=float)
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    echo = array.echoes(r)
    out = np.zeros(len(array), dtype=bool)
    if p.shape[0] == 0 or not echo.any():
        return out
    idx = np.flatnonzero(echo)
    poses = array.sensor_poses(pose)[idx]
    rel = p[:, None, :] - poses[None, :, :2]
    rho = np.hypot(rel[..., 0], rel[..., 1])
    bearing = np.arctan2(rel[..., 1], rel[..., 0]) - poses[None, :, 2]
    bearing = (bearing + np.pi) % (2.0 * np.pi) - np.pi
    widened = array.half_angles[idx] + tolerance / np.maximum(r[idx], tolerance)
    near = (np.abs(rho - r[idx]) <= tolerance) & (np.abs(bearing) <= widened)
    out[idx] = near.any(axis=0)
    return out


def _cone_reach(
    array: UltrasonicArray, pose: ArrayLike, centres: ArrayLike, radii: ArrayLike
) -> tuple[FloatArray, FloatArray, BoolArray]:
    """(K, S) per circle and sensor: the distance [m] to the circle's nearest point inside the
    cone (+inf where the circle does not reach into it), the distance rho to its centre, and
    whether the centre lies inside the cone.
    A circle whose centre bearing b is inside the cone (half-angle h) is nearest at rho - R;
    beyond it, the cone's edge ray, phi = |b| - h off the centre's direction, meets the circle at
    rho cos(phi) - sqrt(R^2 - rho^2 sin^2(phi)) if rho sin(phi) <= R."""
    c = np.asarray(centres, dtype=float).reshape(-1, 2)
    rad = np.asarray(radii, dtype=float).reshape(-1)
    poses = array.sensor_poses(pose)
    rel = c[:, None, :] - poses[None, :, :2]  # (K, S, 2)
    rho = np.hypot(rel[..., 0], rel[..., 1])
    bearing = np.arctan2(rel[..., 1], rel[..., 0]) - poses[None, :, 2]
    bearing = np.abs((bearing + np.pi) % (2.0 * np.pi) - np.pi)
    phi = np.maximum(bearing - array.half_angles[None, :], 0.0)
    off = rho * np.sin(np.minimum(phi, np.pi / 2))
    reach = (off <= rad[:, None]) & (phi < np.pi / 2)
    along = rho * np.cos(phi) - np.sqrt(np.maximum(rad[:, None] ** 2 - off**2, 0.0))
    return np.where(reach, np.maximum(along, 0.0), np.inf), rho, phi == 0.0


def explaining_circles(
    array: UltrasonicArray, ranges: ArrayLike, pose: ArrayLike, centres: ArrayLike, radii: ArrayLike,
    tolerance: float, margin: float,
) -> IntArray:
    """(S,) for every echo the index of a circle (world frame, centres (K, 2), radii (K,) [m])
    that can have caused it, -1 for none: the circle reaches into the cone and holds a point at
    the measured range (within tolerance): its nearest point inside the cone no farther than
    range + tolerance, its farthest no nearer than range - tolerance; and the echo does not show
    its centre free (`beam_free_by_sensor` with this margin). Circles fitted to an arc are its
    chord circles, whose nearest point lies about their radius short of the range; a camera
    circle's nearest point is the surface itself. Of several, the one nearest the sensor."""
    r = np.asarray(ranges, dtype=float)
    out = np.full(len(array), -1, dtype=np.intp)
    echo = array.echoes(r)
    if np.asarray(radii).size == 0 or not echo.any():
        return out
    near, rho, centre_inside = _cone_reach(array, pose, centres, radii)
    far = rho + np.asarray(radii, dtype=float).reshape(-1, 1)
    rr = np.where(echo, r, np.nan)[None, :]
    limit = free_space_limits(array, r, margin)[None, :]
    with np.errstate(invalid="ignore"):
        freed = centre_inside & (rho >= array.min_range[None, :]) & (rho <= limit)
        holds = (near <= rr + tolerance) & (far >= rr - tolerance) & ~freed
    best = np.argmin(np.where(holds, near, np.inf), axis=0)
    found = holds[best, np.arange(len(array))]
    out[found] = best[found]
    return out


def arc_circles(
    array: UltrasonicArray, ranges: ArrayLike, pose: ArrayLike, max_radius: float
) -> tuple[FloatArray, FloatArray, IntArray]:
    """Circles covering every echo's arc, each at most max_radius [m]: the arc at range r over
    the cone (half-angle h) is cut into n = ceil(h / asin(max_radius / r)) equal sub-arcs, and each
    gets its minimum enclosing circle, the one on its chord as diameter (centre r cos(h/n) out
    along the sub-arc's middle bearing, radius r sin(h/n)). Closed form, so no clustering is needed.
    Returns centres (K, 2) [m] in the world frame, radii (K,) [m], and the sensor of each (K,)."""
    if not max_radius > 0:
        raise ValueError(f"max_radius must be > 0, got {max_radius}")
    r = np.asarray(ranges, dtype=float)
    hit = np.flatnonzero(array.echoes(r))
    if hit.size == 0:
        return np.zeros((0, 2)), np.zeros(0), np.zeros(0, dtype=np.intp)
    rr = r[hit]
    half = array.half_angles[hit]
    step = np.arcsin(np.minimum(1.0, max_radius / np.maximum(rr, 1e-9)))
    n = np.maximum(1, np.ceil(half / step - 1e-9)).astype(np.intp)
    sensor = np.repeat(hit, n)
    which = np.repeat(np.arange(hit.size), n)
    j = np.arange(sensor.size) - np.repeat(np.cumsum(n) - n, n)  # sub-arc index within its arc
    sub = (half / n)[which]  # half-angle of each sub-arc
    poses = array.sensor_poses(pose)[hit][which]
    mid = poses[:, 2] - half[which] + (2 * j + 1) * sub
    dist = rr[which] * np.cos(sub)
    centres = np.column_stack([poses[:, 0] + dist * np.cos(mid), poses[:, 1] + dist * np.sin(mid)])
    return centres, rr[which] * np.sin(sub), sensor
