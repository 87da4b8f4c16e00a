"""The robot's body: footprint, wheel geometry and the drive's limits (paper section 5.1, table 1).

Frames: base_link (REP-103: x forward, y left, z up), origin on the floor at the middle of the
axle, which is also the centre of the footprint rectangle. All values SI (m, s, rad).
"""

from __future__ import annotations

import math

from pydantic import BaseModel, ConfigDict, Field


class RobotParams(BaseModel):
    """Geometry and limits of the differential-drive robot (paper section 5.1).

    The config's [planning.robot] table. `body_circles` and `safety_margin` say how the planner
    covers and inflates this footprint; they live here so that the footprint and its covering
    stay one model.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    wheel_radius: float = Field(0.18, gt=0, le=2, description="wheel radius [m]")
    track_width: float = Field(0.40, gt=0, le=10, description="distance between the wheel contact points [m] (2d)")
    length: float = Field(0.75, gt=0, le=20, description="footprint length along x [m], centred on the pose")
    width: float = Field(0.40, gt=0, le=20, description="footprint width along y [m], centred on the pose")
    v_max: float = Field(0.5, gt=0, le=20, description="top linear speed [m/s]")
    v_min: float = Field(0.0, ge=-20, le=0, description="lowest linear speed [m/s]; negative allows reversing")
    omega_max: float = Field(1.5, gt=0, le=20, description="top yaw rate [rad/s]")
    wheel_speed_max: float = Field(0.5, gt=0, le=20, description="top wheel rim speed [m/s]")
    accel_max: float = Field(1.0, gt=0, le=100, description="linear acceleration limit [m/s^2]")
    decel_max: float = Field(1.0, gt=0, le=100, description="linear braking limit [m/s^2]")
    alpha_max: float = Field(3.0, gt=0, le=100, description="yaw acceleration limit [rad/s^2]")
    wheel_accel_max: float = Field(1.5, gt=0, le=100, description="wheel rim acceleration limit [m/s^2]")
    body_circles: int = Field(3, ge=1, le=8, description="circles along x that cover the footprint")
    safety_margin: float = Field(
        0.06, ge=0, description="added to every inflated obstacle [m]; the paper: 10-20 % of the robot radius"
    )

    @property
    def half_track(self) -> float:
        """d of the paper: wheel to chassis centre [m]."""
        return 0.5 * self.track_width

    @property
    def circle_offsets(self) -> tuple[float, ...]:
        """x of each covering circle's centre in base_link [m]."""
        k = self.body_circles
        seg = self.length / k
        return tuple(-0.5 * self.length + seg * (i + 0.5) for i in range(k))

    @property
    def circle_radius(self) -> float:
        """Radius of each covering circle [m]: covers its slice of the rectangle."""
        return math.hypot(0.5 * self.length / self.body_circles, 0.5 * self.width)

    @property
    def circumscribed_radius(self) -> float:
        """Radius of the circle through the footprint's corners [m]."""
        return math.hypot(0.5 * self.length, 0.5 * self.width)

    @property
    def inflation(self) -> float:
        """r_link + safety margin: what each obstacle is inflated by for the body circles [m]."""
        return self.circle_radius + self.safety_margin
