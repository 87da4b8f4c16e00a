"""Pinhole camera on the robot: intrinsics from the field of view, mount pose in base_link.

Frames (REP-103): base_link is x forward, y left, z up, origin on the floor under the robot's
centre; the map/world frame has z = 0 on the floor. The optical frame is z forward (the optical
axis), x right, y down. Pixel coordinates (u, v): u to the right, v down, the centre of pixel
(col, row) at (u, v) = (col, row) (OpenCV's convention), so an image of W x H pixels spans
u in [-0.5, W - 0.5] and v in [-0.5, H - 0.5].

The renderer of the camera twin and the camera perception both use this module, so what the
twin draws and what the perception back-projects agree by construction.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pydantic import BaseModel, ConfigDict, Field, model_validator

FloatArray = NDArray[np.float64]


class CameraModelParams(BaseModel):
    """Image size, field of view and mount pose of the camera (defaults: the paper's 120 x 90 deg
    camera on top of the 0.4 m tall robot, scaled down to a 320 x 240 image)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    width: int = Field(320, ge=8, le=8192, description="image width [px]")
    height: int = Field(240, ge=8, le=8192, description="image height [px]")
    hfov_deg: float = Field(120.0, gt=1.0, lt=179.0, description="horizontal field of view [deg]")
    vfov_deg: float = Field(90.0, gt=1.0, lt=179.0, description="vertical field of view [deg]")
    x: float = Field(0.25, description="optical centre along base_link x [m]")
    y: float = Field(0.0, description="optical centre along base_link y [m]")
    z: float = Field(0.45, gt=0.0, description="optical centre height above the floor [m]")
    pitch_deg: float = Field(20.0, ge=-89.0, le=89.0, description="optical axis below the horizontal, positive down [deg]")
    yaw_deg: float = Field(0.0, ge=-180.0, le=180.0, description="optical axis yaw from base_link x, CCW [deg]")

    @model_validator(mode="after")
    def _check_sees_floor(self) -> "CameraModelParams":
        if self.pitch_deg + 0.5 * self.vfov_deg <= 0.0:
            raise ValueError(
                f"pitch_deg ({self.pitch_deg}) + vfov_deg/2 ({0.5 * self.vfov_deg}) must be > 0: "
                "the camera must see the floor"
            )
        if abs(self.pitch_deg) + 0.5 * self.vfov_deg >= 90.0:
            raise ValueError(
                f"|pitch_deg| ({abs(self.pitch_deg)}) + vfov_deg/2 ({0.5 * self.vfov_deg}) must be < 90: "
                "every visible point must lie ahead of the camera"
            )
        return self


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
    """The pinhole model: projection of world points and back-projection of pixels onto the floor.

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

    # --- intrinsics -------------------------------------------------------------------------
    @property
    def K(self) -> FloatArray:
        """3x3 intrinsic matrix [px]."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def horizon_row(self) -> float:
        """Image row v of the horizon [px] (the camera has no roll): rows below it see the floor."""
        return self.cy - self.fy * math.tan(self.pitch)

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
        z = np.where(front, p[:, 2], np.nan)
        uv = np.stack([self.fx * p[:, 0] / z + self.cx, self.fy * p[:, 1] / z + self.cy], axis=1)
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
        d = np.stack([(q[:, 0] - self.cx) / self.fx, (q[:, 1] - self.cy) / self.fy, np.ones(len(q))], axis=1)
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


def transform_points_to_world(points_base: ArrayLike, pose: ArrayLike) -> FloatArray:
    """(N,2) points in base_link -> (N,2) in the world for a robot pose (x [m], y [m], yaw [rad])."""
    p = np.asarray(points_base, dtype=np.float64).reshape(-1, 2)
    x, y, yaw = (float(v) for v in np.asarray(pose, dtype=np.float64)[:3])
    c, s = math.cos(yaw), math.sin(yaw)
    return np.stack([x + c * p[:, 0] - s * p[:, 1], y + s * p[:, 0] + c * p[:, 1]], axis=1)
