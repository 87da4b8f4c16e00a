"""Wheel odometry: the pose of base_link in the odom frame from the wheel encoders (REP-105).

Each update takes the cumulative wheel angles [rad] (positive rolling forward, [left, right], as
`hal.motors.WheelState.position` gives them). Between two updates each wheel rolled
s = r·Δφ; the body moved ds = (s_R + s_L)/2 and turned dθ = (s_R − s_L)/(2d), and assuming a
constant twist over the interval the pose follows the exact arc (robotd.planning.kinematics,
``integrate_arc`` with v·Δt = ds and ω·Δt = dθ). The odom frame starts at the configured
initial pose (given in the map frame), so without localisation map = odom.

Bad input never moves the pose: a missing or non-finite angle is counted and skipped (the
next good reading continues from the last good one), and an implausible jump (a wheel rolling
more than `max_step` plus twice its top speed times the time since the last reading, e.g. an
encoder reset after a controller reboot) re-baselines instead of teleporting the robot; a late
control cycle on a slow computer is not a jump. `PoseHistory` keeps recent poses so that a camera frame can be placed
with the pose at its capture time.
"""

from __future__ import annotations

import math
import threading
from collections import Counter, deque

import numpy as np
from numpy.typing import ArrayLike

from robotd.planning.kinematics import integrate_arc, wrap_angle
from robotd.planning.obstacles import FloatArray


class Odometry:
    """Dead reckoning from wheel angles.

    wheel_radius [m]; half_track d [m] (half the distance between the wheels); initial_pose
    (x [m], y [m], yaw [rad]) of the odom origin in the map frame; max_step [m] and
    max_wheel_speed [m/s]: a wheel rolling more than max_step + 2 max_wheel_speed Δt between two
    readings Δt apart counts as a jump.
    `counters`: updates, missing, non_finite, jumps, rebases.
    """

    def __init__(
        self,
        wheel_radius: float,
        half_track: float,
        initial_pose: ArrayLike = (0.0, 0.0, 0.0),
        max_step: float = 0.5,
        max_wheel_speed: float = 0.0,
    ) -> None:
        if not (wheel_radius > 0 and half_track > 0 and max_step > 0 and max_wheel_speed >= 0):
            raise ValueError("wheel_radius, half_track and max_step must be > 0, max_wheel_speed >= 0")
        self.wheel_radius = float(wheel_radius)
        self.half_track = float(half_track)
        self.max_step = float(max_step)
        self.max_wheel_speed = float(max_wheel_speed)
        self._last_t: float | None = None
        self.counters: Counter[str] = Counter()
        self._pose = np.zeros(3)
        self._last: FloatArray | None = None
        self.distance = 0.0
        self.reset(initial_pose)

    @property
    def pose(self) -> FloatArray:
        """(3,) x [m], y [m], yaw [rad] in [-π, π) of base_link in the odom frame (a copy)."""
        return self._pose.copy()

    def reset(self, pose: ArrayLike) -> None:
        """Put the robot at `pose` and forget the wheel baseline; distance restarts at 0."""
        p = np.asarray(pose, dtype=float).reshape(3)
        if not np.all(np.isfinite(p)):
            raise ValueError(f"odometry pose must be finite, got {p.tolist()}")
        self._pose = np.array([p[0], p[1], float(wrap_angle(p[2]))])
        self._last = None
        self.distance = 0.0

    def rebase(self) -> None:
        """Take the next reading as the new baseline (after a driver restart; the pose stays)."""
        self._last = None
        self.counters["rebases"] += 1

    def update(self, left: float | None, right: float | None, t: float | None = None) -> bool:
        """Integrate the wheel angles [rad] read at time `t` [s] (None: no time allowance for the
        jump test); True when the pose was advanced."""
        if left is None or right is None:
            self.counters["missing"] += 1
            return False
        angles = np.array([left, right], dtype=float)
        if not np.all(np.isfinite(angles)):
            self.counters["non_finite"] += 1
            return False
        last, self._last = self._last, angles
        last_t, self._last_t = self._last_t, t
        if last is None:
            return False
        rolled = self.wheel_radius * (angles - last)  # [m] per wheel
        elapsed = t - last_t if t is not None and last_t is not None else 0.0
        if float(np.max(np.abs(rolled))) > self.max_step + 2.0 * self.max_wheel_speed * max(elapsed, 0.0):
            self.counters["jumps"] += 1
            return False
        ds = 0.5 * float(rolled[0] + rolled[1])
        dtheta = float(rolled[1] - rolled[0]) / (2.0 * self.half_track)
        self._pose = integrate_arc(self._pose, ds, dtheta, 1.0)
        self.distance += abs(ds)
        self.counters["updates"] += 1
        return True


class PoseHistory:
    """The last `maxlen` (t [s], pose) pairs; `at(t)` interpolates between the two around t.

    Thread-safe: the control loop adds, the camera worker reads.
    """

    def __init__(self, maxlen: int = 50) -> None:
        self._items: deque[tuple[float, FloatArray]] = deque(maxlen=maxlen)
        self._lock = threading.Lock()

    def add(self, t: float, pose: ArrayLike) -> None:
        p = np.asarray(pose, dtype=float).reshape(3)
        if not (math.isfinite(t) and np.all(np.isfinite(p))):
            return
        with self._lock:
            self._add(t, p)

    def _add(self, t: float, p: FloatArray) -> None:
        if self._items and t <= self._items[-1][0]:
            if t == self._items[-1][0]:  # same instant: the newer reading wins; older ones are dropped
                self._items[-1] = (t, p.copy())
            return
        self._items.append((t, p.copy()))

    def at(self, t: float) -> FloatArray | None:
        """The pose at time t (clamped to the oldest / newest kept); None when empty."""
        with self._lock:
            items = list(self._items)
        if not items:
            return None
        if t <= items[0][0]:
            return items[0][1].copy()
        if t >= items[-1][0]:
            return items[-1][1].copy()
        times = np.fromiter((i[0] for i in items), float, len(items))
        k = int(np.searchsorted(times, t))
        (t0, p0), (t1, p1) = items[k - 1], items[k]
        w = (t - t0) / (t1 - t0)
        yaw = p0[2] + w * float(wrap_angle(p1[2] - p0[2]))
        return np.array([p0[0] + w * (p1[0] - p0[0]), p0[1] + w * (p1[1] - p0[1]), float(wrap_angle(yaw))])
