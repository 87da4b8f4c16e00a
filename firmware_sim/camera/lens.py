"""The camera twin's own optics: mount, pinhole projection and lens distortion.

The twin renders with this module, not with robotd's perception model: the numbers come from the
robot description (through `firmware_sim.truth.CameraTruth`, which may carry a deliberate mount
error), the code is the twin's. Perception must be calibrated for the distortion and the mount
it finds here; if its calibration is wrong, the obstacles it reports are wrong.

Frames: base_link (REP-103: x forward, y left, z up, origin on the floor under the robot's
centre); the optical frame: z along the optical axis, x right, y down. Pixels (u, v): u right,
v down, the centre of pixel (col, row) at (col, row).

How a distorted camera is drawn: the scene is rendered by a pinhole camera with the same focal
lengths onto a canvas large enough to hold every ray the distorted image sees (`PinholeCanvas`),
then resampled into the image through the distortion map (`TwinCamera.map_x`, `map_y`): the
image pixel at distorted normalised coordinates x_d looks along the undistorted x_u with
distort(x_u) = x_d (Brown-Conrady, coefficients k1, k2, p1, p2, k3).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from firmware_sim.truth import CameraTruth

FloatArray = NDArray[np.float64]

_UNDISTORT_ITERATIONS = 100
_UNDISTORT_TOLERANCE = 1e-10  # normalised units: far below a pixel
_CANVAS_MARGIN = 2  # [px] around the rays the image needs


def optical_axes_in_base(pitch: float, yaw: float) -> FloatArray:
    """(3,3) rotation whose columns are the optical x (right), y (down), z (forward) axes written
    in base_link, for an optical axis pitched down by `pitch` and turned CCW by `yaw` [rad]."""
    cp, sp, cy, sy = math.cos(pitch), math.sin(pitch), math.cos(yaw), math.sin(yaw)
    forward = np.array([cp * cy, cp * sy, -sp])
    right = np.array([sy, -cy, 0.0])
    down = np.cross(forward, right)
    return np.column_stack([right, down, forward])


def distort(xy: ArrayLike, coefficients: tuple[float, float, float, float, float]) -> FloatArray:
    """(N,2) undistorted normalised coordinates -> (N,2) distorted ones (Brown-Conrady)."""
    k1, k2, p1, p2, k3 = coefficients
    q = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    x, y = q[:, 0], q[:, 1]
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return np.stack([xd, yd], axis=1)


def undistort(xy_distorted: ArrayLike, coefficients: tuple[float, float, float, float, float]) -> FloatArray:
    """(N,2) distorted normalised coordinates -> (N,2) undistorted ones, by fixed-point iteration
    x_u <- (x_d - tangential(x_u)) / radial(x_u); raises ValueError if it does not converge."""
    k1, k2, p1, p2, k3 = coefficients
    target = np.asarray(xy_distorted, dtype=np.float64).reshape(-1, 2)
    q = target.copy()
    for _ in range(_UNDISTORT_ITERATIONS):
        x, y = q[:, 0], q[:, 1]
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        tx = 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
        ty = p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
        q = np.stack([(target[:, 0] - tx) / radial, (target[:, 1] - ty) / radial], axis=1)
        if np.max(np.abs(distort(q, coefficients) - target), initial=0.0) < _UNDISTORT_TOLERANCE:
            return q
    raise ValueError(f"lens distortion {coefficients} cannot be inverted over the image (no convergence)")


class PinholeCanvas:
    """A distortion-free pinhole camera: `width` x `height` pixels, focal lengths fx, fy and
    principal point cx, cy [px], optical centre `t_base` (3,) [m] and axes `R_base_optical` in
    base_link, `yaw` of the optical axis [rad]."""

    def __init__(self, width: int, height: int, fx: float, fy: float, cx: float, cy: float,
                 position: tuple[float, float, float], pitch: float, yaw: float) -> None:
        self.width, self.height = int(width), int(height)
        self.fx, self.fy, self.cx, self.cy = float(fx), float(fy), float(cx), float(cy)
        self.pitch, self.yaw = float(pitch), float(yaw)
        self.t_base = np.asarray(position, dtype=np.float64)
        self.R_base_optical = optical_axes_in_base(self.pitch, self.yaw)

    def camera_pose_world(self, pose: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """(R_world_optical (3,3), optical centre in the world (3,)) for a robot pose (x, y, yaw)."""
        x, y, yaw = (float(v) for v in np.asarray(pose, dtype=np.float64)[:3])
        c, s = math.cos(yaw), math.sin(yaw)
        Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return Rz @ self.R_base_optical, Rz @ self.t_base + np.array([x, y, 0.0])

    def project_optical(self, points_optical: ArrayLike, near: float = 1e-6) -> tuple[FloatArray, NDArray[np.bool_]]:
        """(N,3) optical points -> ((N,2) canvas pixels, (N,) z > near); NaN behind."""
        p = np.asarray(points_optical, dtype=np.float64).reshape(-1, 3)
        front = p[:, 2] > near
        z = np.where(front, p[:, 2], np.nan)
        return np.stack([self.fx * p[:, 0] / z + self.cx, self.fy * p[:, 1] / z + self.cy], axis=1), front

    def pixel_rays_base(self, uv: ArrayLike) -> FloatArray:
        """(N,2) canvas pixels -> (N,3) unit ray directions in base_link."""
        q = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        d = np.column_stack([(q[:, 0] - self.cx) / self.fx, (q[:, 1] - self.cy) / self.fy, np.ones(len(q))])
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        return d @ self.R_base_optical.T

    def ground_points(self, uv: ArrayLike, min_depression: float = 1e-3) -> tuple[FloatArray, NDArray[np.bool_]]:
        """(N,2) canvas pixels -> ((N,2) floor points in base_link [m], NaN off the floor; (N,) the
        ray points down by more than `min_depression` (unit-ray z))."""
        d = self.pixel_rays_base(uv)
        hits = d[:, 2] < -min_depression
        s = np.where(hits, -self.t_base[2] / np.where(hits, d[:, 2], -1.0), np.nan)
        return self.t_base[:2] + s[:, None] * d[:, :2], hits


class TwinCamera:
    """The simulated camera: output image size, its pinhole canvas, and the distortion maps.

    `canvas` is the pinhole camera the renderer draws with; `map_x`, `map_y` (H,W) float32 give,
    for every image pixel, the canvas pixel it shows (None without distortion: the canvas is the
    image).
    """

    def __init__(self, truth: CameraTruth) -> None:
        self.truth = truth
        self.width, self.height = truth.width, truth.height
        self.distorted = any(c != 0.0 for c in truth.distortion)
        self.map_x: NDArray[np.float32] | None = None
        self.map_y: NDArray[np.float32] | None = None
        if not self.distorted:
            self.canvas = PinholeCanvas(truth.width, truth.height, truth.fx, truth.fy, truth.cx, truth.cy,
                                        truth.position, truth.pitch, truth.yaw)
            return
        vv, uu = np.mgrid[0 : truth.height, 0 : truth.width].astype(np.float64)
        xd = np.stack([(uu.ravel() - truth.cx) / truth.fx, (vv.ravel() - truth.cy) / truth.fy], axis=1)
        xu = undistort(xd, truth.distortion)
        cu = truth.fx * xu[:, 0] + truth.cx
        cv = truth.fy * xu[:, 1] + truth.cy
        u0 = math.floor(float(cu.min())) - _CANVAS_MARGIN
        v0 = math.floor(float(cv.min())) - _CANVAS_MARGIN
        width = math.ceil(float(cu.max())) + _CANVAS_MARGIN + 1 - u0
        height = math.ceil(float(cv.max())) + _CANVAS_MARGIN + 1 - v0
        self.canvas = PinholeCanvas(width, height, truth.fx, truth.fy, truth.cx - u0, truth.cy - v0,
                                    truth.position, truth.pitch, truth.yaw)
        self.map_x = np.ascontiguousarray((cu - u0).reshape(truth.height, truth.width), dtype=np.float32)
        self.map_y = np.ascontiguousarray((cv - v0).reshape(truth.height, truth.width), dtype=np.float32)

    def project(self, points: ArrayLike, pose: ArrayLike | None = None) -> tuple[FloatArray, NDArray[np.bool_]]:
        """(N,3) points in the world (pose given) or base_link -> ((N,2) image pixels, (N,) inside
        the image and in front of the camera)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        c = self.canvas
        if pose is None:
            R, t = c.R_base_optical, c.t_base
        else:
            R, t = c.camera_pose_world(pose)
        q = (p - t) @ R
        front = q[:, 2] > 1e-6
        z = np.where(front, q[:, 2], np.nan)
        xy = np.stack([q[:, 0] / z, q[:, 1] / z], axis=1)
        if self.distorted:
            xy = distort(xy, self.truth.distortion)
        uv = np.stack([self.truth.fx * xy[:, 0] + self.truth.cx, self.truth.fy * xy[:, 1] + self.truth.cy], axis=1)
        with np.errstate(invalid="ignore"):
            inside = front & (uv[:, 0] >= -0.5) & (uv[:, 0] <= self.width - 0.5) & (uv[:, 1] >= -0.5) & (uv[:, 1] <= self.height - 0.5)
        return uv, inside
