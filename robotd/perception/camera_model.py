"""The camera as perception models it: pinhole intrinsics from the field of view, the lens
distortion it was calibrated with, and its mount pose in base_link (all from the robot
description, robotd.description.CameraModelParams).

Frames (REP-103): base_link is x forward, y left, z up, origin on the floor under the robot's
centre; the map/world frame has z = 0 on the floor. The optical frame is z forward (the optical
axis), x right, y down. Pixel coordinates (u, v): u to the right, v down, the centre of pixel
(col, row) at (u, v) = (col, row) (OpenCV's convention), so an image of W x H pixels spans
u in [-0.5, W - 0.5] and v in [-0.5, H - 0.5].

Pixels are distorted image coordinates: projection applies the Brown-Conrady distortion
(cv2.projectPoints), back-projection removes it (cv2.undistortPoints, iterated to convergence).
The firmware twin renders with its own projection code (firmware_sim.camera.lens), so a wrong
calibration here shows up as an error in the obstacles perception reports.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from robotd.description import CameraModelParams

FloatArray = NDArray[np.float64]

#: cv2.undistortPoints runs 5 fixed iterations by default; iterate to convergence instead
_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-10)


def _rot_z(a: float) -> FloatArray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rot_y(a: float) -> FloatArray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


# Columns: the optical x (right), y (down), z (forward) axes written in base_link, camera level.
_OPTICAL_TO_BASE_LEVEL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def _as_points3(points: ArrayLike) -> FloatArray:
    """(N,2) floor points (z = 0) or (N,3) points -> (N,3) float array."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim == 1:
        p = p[None, :]
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise ValueError(f"points must be (N,2) or (N,3), got shape {p.shape}")
    if p.shape[1] == 2:
        p = np.concatenate([p, np.zeros((p.shape[0], 1))], axis=1)
    return p


class CameraModel:
    """The calibrated camera: projection of world points and back-projection of pixels onto the floor.

    `pose` arguments are the robot's (x [m], y [m], yaw [rad]) in the world frame; None means the
    points are in base_link.
    """

    def __init__(self, params: CameraModelParams | None = None) -> None:
        self.params = params or CameraModelParams()
        p = self.params
        self.width = p.width
        self.height = p.height
        self.fx = 0.5 * p.width / math.tan(0.5 * math.radians(p.hfov_deg))
        self.fy = 0.5 * p.height / math.tan(0.5 * math.radians(p.vfov_deg))
        self.cx = 0.5 * (p.width - 1)
        self.cy = 0.5 * (p.height - 1)
        self.pitch = math.radians(p.pitch_deg)
        self.yaw = math.radians(p.yaw_deg)
        #: optical -> base_link rotation; columns are the optical axes in base_link
        self.R_base_optical = _rot_z(self.yaw) @ _rot_y(self.pitch) @ _OPTICAL_TO_BASE_LEVEL
        #: optical centre in base_link [m]
        self.t_base = np.array([p.x, p.y, p.z])
        #: (5,) k1, k2, p1, p2, k3
        self.dist = np.array(p.distortion, dtype=np.float64)
        self.distorted = bool(np.any(self.dist != 0.0))
        #: normalised radius where the radial distortion stops growing (beyond it, points fold back
        #: into the image): points farther off-axis do not project
        self.max_radius = _fold_radius(self.dist)
        self.horizon_row = self._horizon_row()

    # --- intrinsics -------------------------------------------------------------------------
    @property
    def K(self) -> FloatArray:
        """3x3 intrinsic matrix [px]."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def _horizon_row(self) -> float:
        """Lowest image row v [px] the horizon reaches inside the image (the camera has no roll):
        every row below it sees the floor. Without distortion the horizon is the straight row
        cy - fy tan(pitch); distortion bends it."""
        level = self.cy - self.fy * math.tan(self.pitch)
        if not self.distorted:
            return level
        bearings = np.linspace(-0.5 * math.pi + 1e-3, 0.5 * math.pi - 1e-3, 721) + self.yaw
        far = np.stack([np.cos(bearings), np.sin(bearings), np.zeros_like(bearings)], axis=1) * 1e6
        uv, front = self.project_optical(self.to_optical(far + self.t_base))
        cols = front & (uv[:, 0] >= -0.5) & (uv[:, 0] <= self.width - 0.5)
        return float(np.max(uv[cols, 1])) if cols.any() else level

    # --- frames -----------------------------------------------------------------------------
    def camera_pose_world(self, pose: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """(R_world_optical (3,3), optical centre in the world (3,)) for a robot pose (x, y, yaw)."""
        x, y, yaw = (float(v) for v in np.asarray(pose, dtype=np.float64)[:3])
        Rz = _rot_z(yaw)
        return Rz @ self.R_base_optical, Rz @ self.t_base + np.array([x, y, 0.0])

    def to_optical(self, points: ArrayLike, pose: ArrayLike | None = None) -> FloatArray:
        """(N,2|3) points in the world (pose given) or base_link (pose None) -> (N,3) optical [m]."""
        p = _as_points3(points)
        if pose is None:
            R, t = self.R_base_optical, self.t_base
        else:
            R, t = self.camera_pose_world(pose)
        return (p - t) @ R  # row-wise R^T (p - t)

    def from_optical(self, points_optical: ArrayLike, pose: ArrayLike | None = None) -> FloatArray:
        """(N,3) optical-frame points -> (N,3) world (pose given) or base_link (pose None) [m]."""
        p = np.asarray(points_optical, dtype=np.float64).reshape(-1, 3)
        if pose is None:
            R, t = self.R_base_optical, self.t_base
        else:
            R, t = self.camera_pose_world(pose)
        return p @ R.T + t

    # --- projection -------------------------------------------------------------------------
    def project_optical(self, points_optical: ArrayLike, near: float = 1e-6) -> tuple[FloatArray, NDArray[np.bool_]]:
        """(N,3) optical points -> ((N,2) pixels (u, v), (N,) in front: z > near); NaN behind."""
        p = np.asarray(points_optical, dtype=np.float64).reshape(-1, 3)
        front = p[:, 2] > near
        uv = np.full((len(p), 2), np.nan)
        if front.any():
            q = p[front]
            if self.distorted:
                projected, _ = cv2.projectPoints(q.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), self.K, self.dist)
                projected = projected.reshape(-1, 2)
                folded = np.hypot(q[:, 0], q[:, 1]) / q[:, 2] >= self.max_radius
                projected[folded] = np.nan
                uv[front] = projected
            else:
                uv[front] = np.stack([self.fx * q[:, 0] / q[:, 2] + self.cx, self.fy * q[:, 1] / q[:, 2] + self.cy], axis=1)
        return uv, front

    def project(self, points: ArrayLike, pose: ArrayLike | None = None) -> tuple[FloatArray, NDArray[np.bool_]]:
        """Project (N,2) floor points or (N,3) points, world (pose given) or base_link (pose None).

        Returns ((N,2) pixels (u, v) [px], NaN for points behind the camera; (N,) bool: in front of
        the camera and inside the image).
        """
        uv, front = self.project_optical(self.to_optical(points, pose))
        inside = front & self.in_image(uv)
        return uv, inside

    def in_image(self, uv: ArrayLike) -> NDArray[np.bool_]:
        """(N,) bool: pixel coordinates inside the image area (NaN -> False)."""
        q = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        with np.errstate(invalid="ignore"):
            return (
                (q[:, 0] >= -0.5)
                & (q[:, 0] <= self.width - 0.5)
                & (q[:, 1] >= -0.5)
                & (q[:, 1] <= self.height - 0.5)
            )

    # --- back-projection --------------------------------------------------------------------
    def pixel_rays(self, uv: ArrayLike) -> FloatArray:
        """(N,2) pixels -> (N,3) unit ray directions in the optical frame."""
        q = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        if self.distorted and len(q):
            xy = cv2.undistortPoints(q.reshape(-1, 1, 2), self.K, self.dist, criteria=_UNDISTORT_CRITERIA).reshape(-1, 2)
        else:
            xy = np.stack([(q[:, 0] - self.cx) / self.fx, (q[:, 1] - self.cy) / self.fy], axis=1)
        d = np.column_stack([xy, np.ones(len(q))])
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    def pixel_rays_base(self, uv: ArrayLike) -> FloatArray:
        """(N,2) pixels -> (N,3) unit ray directions in base_link."""
        return self.pixel_rays(uv) @ self.R_base_optical.T

    def ground_points(
        self, uv: ArrayLike, pose: ArrayLike | None = None, min_depression: float = 1e-3
    ) -> tuple[FloatArray, NDArray[np.bool_]]:
        """Inverse perspective mapping: (N,2) pixels -> floor (z = 0) points.

        Returns ((N,2) x, y [m] in the world (pose given) or base_link (pose None), NaN where the
        ray does not reach the floor; (N,) bool: the ray points down by more than `min_depression`
        (unit-ray z component) and so meets the floor ahead of the camera).
        """
        d = self.pixel_rays_base(uv)
        hits = d[:, 2] < -min_depression
        s = np.where(hits, -self.t_base[2] / np.where(hits, d[:, 2], -1.0), np.nan)
        xy = self.t_base[:2] + s[:, None] * d[:, :2]
        if pose is not None:
            xy = transform_points_to_world(xy, pose)
        return xy, hits


def _fold_radius(dist: FloatArray) -> float:
    """Normalised radius where r (1 + k1 r^2 + k2 r^4 + k3 r^6) first stops increasing (inf: never, up to 100)."""
    k1, k2, _, _, k3 = (float(v) for v in dist)
    r = np.linspace(0.0, 100.0, 200_001)
    r2 = r * r
    slope = 1.0 + 3.0 * k1 * r2 + 5.0 * k2 * r2 * r2 + 7.0 * k3 * r2 * r2 * r2
    falling = np.flatnonzero(slope <= 0.0)
    return float(r[falling[0]]) if falling.size else math.inf


def transform_points_to_world(points_base: ArrayLike, pose: ArrayLike) -> FloatArray:
    """(N,2) points in base_link -> (N,2) in the world for a robot pose (x [m], y [m], yaw [rad])."""
    p = np.asarray(points_base, dtype=np.float64).reshape(-1, 2)
    x, y, yaw = (float(v) for v in np.asarray(pose, dtype=np.float64)[:3])
    c, s = math.cos(yaw), math.sin(yaw)
    return np.stack([x + c * p[:, 0] - s * p[:, 1], y + s * p[:, 0] + c * p[:, 1]], axis=1)
