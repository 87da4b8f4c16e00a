"""The camera the robot carries: image size, intrinsics, lens distortion and mount pose.

Frames (REP-103): base_link is x forward, y left, z up, origin on the floor under the robot's
centre. The optical frame is z forward (the optical axis), x right, y down. Pixel coordinates
(u, v): u to the right, v down, the centre of pixel (col, row) at (u, v) = (col, row).

Intrinsics: fx = (W/2) / tan(hfov/2), fy = (H/2) / tan(vfov/2), principal point at the image
centre ((W-1)/2, (H-1)/2). Lens distortion is the Brown-Conrady ("plumb bob") model OpenCV
calibrates, coefficients (k1, k2, p1, p2, k3), applied to normalised coordinates (x, y) = (X/Z, Y/Z):

    r^2 = x^2 + y^2
    x_d = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2)
    y_d = y (1 + k1 r^2 + k2 r^4 + k3 r^6) + p1 (r^2 + 2 y^2) + 2 p2 x y

so a pixel is (fx x_d + cx, fy y_d + cy). The field of view sets the focal lengths; with barrel
distortion (k1 < 0) the image sees somewhat more than hfov x vfov. Calibrate a real camera
(cv2.calibrateCamera) and enter its coefficients and its mount here.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator


class CameraModelParams(BaseModel):
    """Image size, field of view, lens distortion and mount pose of the camera (the config's
    [camera.model] table). Defaults: the paper's 120 x 90 deg camera on top of the 0.4 m tall robot,
    scaled down to a 320 x 240 image, with the mild barrel distortion of a wide-angle lens."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    width: int = Field(320, ge=8, le=8192, description="image width [px]")
    height: int = Field(240, ge=8, le=8192, description="image height [px]")
    hfov_deg: float = Field(120.0, gt=1.0, lt=179.0, description="horizontal field of view of the focal length fx [deg]")
    vfov_deg: float = Field(90.0, gt=1.0, lt=179.0, description="vertical field of view of the focal length fy [deg]")
    x: float = Field(0.25, description="optical centre along base_link x [m]")
    y: float = Field(0.0, description="optical centre along base_link y [m]")
    z: float = Field(0.45, gt=0.0, description="optical centre height above the floor [m]")
    pitch_deg: float = Field(20.0, ge=-89.0, le=89.0, description="optical axis below the horizontal, positive down [deg]")
    yaw_deg: float = Field(0.0, ge=-180.0, le=180.0, description="optical axis yaw from base_link x, CCW [deg]")
    k1: float = Field(-0.02, ge=-1.0, le=1.0, description="radial distortion coefficient k1 (OpenCV order)")
    k2: float = Field(0.0, ge=-1.0, le=1.0, description="radial distortion coefficient k2")
    p1: float = Field(0.0, ge=-0.1, le=0.1, description="tangential distortion coefficient p1")
    p2: float = Field(0.0, ge=-0.1, le=0.1, description="tangential distortion coefficient p2")
    k3: float = Field(0.0, ge=-1.0, le=1.0, description="radial distortion coefficient k3")

    @property
    def distortion(self) -> tuple[float, float, float, float, float]:
        """(k1, k2, p1, p2, k3), OpenCV's order."""
        return (self.k1, self.k2, self.p1, self.p2, self.k3)

    @property
    def image_corner_radius(self) -> float:
        """Largest normalised (distorted) radius of any image point: the corner's."""
        tx = math.tan(0.5 * math.radians(self.hfov_deg)) * self.width / (self.width - 1)
        ty = math.tan(0.5 * math.radians(self.vfov_deg)) * self.height / (self.height - 1)
        return math.hypot(tx, ty)

    @model_validator(mode="after")
    def _check(self) -> CameraModelParams:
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
        # the radial map r -> r (1 + k1 r^2 + k2 r^4 + k3 r^6) must grow until it covers the image
        # (and 10 % beyond), or some pixels would have no (or two) rays
        limit = 1.1 * self.image_corner_radius
        r = np.linspace(0.0, 4.0 * limit, 4001)
        r2 = r * r
        rd = r * (1.0 + self.k1 * r2 + self.k2 * r2 * r2 + self.k3 * r2 * r2 * r2)
        rising = np.diff(rd) > 0.0
        first_fall = int(np.argmin(rising)) if not rising.all() else len(rising)
        if float(rd[: first_fall + 1].max()) < limit:
            raise ValueError(
                f"distortion (k1 {self.k1}, k2 {self.k2}, k3 {self.k3}) folds over inside the image: the radial "
                f"map must increase up to the normalised radius {limit:.3f} (image corner + 10 %)"
            )
        return self
