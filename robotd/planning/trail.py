"""The robot's trail: the space its body has swept, newest last.

Behind a robot whose sensors all face forwards nothing is seen; the one space there known to be
free of static obstacles is the space the body itself came through. A back-up recovery that keeps
the body's covering circles on the paths those circles drove backs along that way instead of
swinging its rear into what it cannot see.

Poses (x [m], y [m], yaw [rad]) in the frame of the poses the controller is given (odom or map).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .kinematics import body_points, wrap_angle
from .obstacles import FloatArray


class Trail:
    """The last `max_poses` poses, one each time a covering circle (`offsets` (B,) [m] along the
    body's x axis, the centre included) has moved `spacing` [m]; the path each circle drove is
    the polyline through its positions at those poses. A step longer than `max_step` [m] (a pose
    that jumped: relocalisation, a reset) starts the trail again: the straight segment across
    the jump was never driven."""

    def __init__(self, offsets: ArrayLike, spacing: float = 0.05, max_poses: int = 200, max_step: float = 0.5) -> None:
        if spacing <= 0.0 or max_poses < 2 or max_step <= 0.0:
            raise ValueError(f"need spacing ({spacing}) > 0, max_poses ({max_poses}) >= 2, max_step ({max_step}) > 0")
        self.offsets = np.unique(np.append(np.asarray(offsets, dtype=float), 0.0))
        self.spacing, self.max_poses, self.max_step = spacing, max_poses, max_step
        self._reach = float(np.abs(self.offsets).max())
        self._poses: list[tuple[float, float, float]] = []
        self._last: tuple[float, float, float] | None = None

    def add(self, pose: FloatArray) -> None:
        """Record this control step's pose (3,) [m, m, rad]."""
        now = (float(pose[0]), float(pose[1]), float(pose[2]))
        if self._last is not None and np.hypot(now[0] - self._last[0], now[1] - self._last[1]) > self.max_step:
            self._poses.clear()
        self._last = now
        if self._poses:
            x, y, yaw = self._poses[-1]
            moved = np.hypot(now[0] - x, now[1] - y) + self._reach * abs(wrap_angle(now[2] - yaw))
            if moved < self.spacing:
                return
        self._poses.append(now)
        if len(self._poses) > self.max_poses:
            del self._poses[0]

    def poses(self) -> FloatArray:
        """(K, 3) the recorded poses, oldest first, ending at the latest; (0, 3) before the first."""
        out = list(self._poses)
        if self._last is not None and (not out or out[-1] != self._last):
            out.append(self._last)
        return np.asarray(out, dtype=float).reshape(-1, 3)

    def distance(self, points: FloatArray) -> FloatArray:
        """Distance [m] of each point (..., 2) to the nearest covering circle's path; inf while
        the trail holds fewer than two poses (no way the robot came is known)."""
        pts = np.asarray(points, dtype=float)
        poses = self.poses()
        if len(poses) < 2:
            return np.full(pts.shape[:-1], np.inf)
        circles = body_points(poses, self.offsets)  # (K, B, 2)
        a = circles[:-1].reshape(-1, 2)
        ab = np.diff(circles, axis=0).reshape(-1, 2)  # (S, 2), S = (K - 1) B
        rel = pts[..., None, :] - a  # (..., S, 2)
        den = np.maximum(np.einsum("sk,sk->s", ab, ab), 1e-12)
        u = np.clip(np.einsum("...sk,sk->...s", rel, ab) / den, 0.0, 1.0)
        d = rel - u[..., None] * ab
        return np.sqrt(np.einsum("...sk,...sk->...s", d, d).min(axis=-1))
