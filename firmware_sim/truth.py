"""The robot the twin simulates: the description's numbers, optionally with a known mismatch.

The twin is a witness, not a mirror. It takes the robot description's numbers
(robotd.description: what robotd believes the robot is) and nothing else from robotd, and builds
from them its own truth: `RobotTruth`, plain numbers in SI units and base_link (REP-103). A
`TruthOverride` makes the simulated robot differ from the described one on purpose (a wheel
2 % larger than configured, a camera mounted 1 degree steeper), so the benchmarks can show what a
wrong description costs. A scenario's [truth] table and `SimRigConfig.truth` are such overrides.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pydantic import BaseModel, ConfigDict, Field

from robotd.description import CameraModelParams, RobotDescription, UltrasonicMount


class TruthOverride(BaseModel):
    """How the simulated robot differs from its description (all neutral by default)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    wheel_radius_scale: float = Field(1.0, gt=0.5, lt=2.0, description="true wheel radius / described radius")
    track_width_scale: float = Field(1.0, gt=0.5, lt=2.0, description="true wheel track / described track")
    camera_pitch_offset_deg: float = Field(0.0, ge=-10.0, le=10.0, description="true camera pitch - described [deg]")
    camera_yaw_offset_deg: float = Field(0.0, ge=-10.0, le=10.0, description="true camera yaw - described [deg]")
    camera_z_offset: float = Field(0.0, ge=-0.2, le=0.2, description="true camera height - described [m]")

    @property
    def neutral(self) -> bool:
        """True when the simulated robot is the described one."""
        return self == TruthOverride()

    def combined(self, other: TruthOverride) -> TruthOverride:
        """Both mismatches at once (scales multiply, offsets add)."""
        return TruthOverride(
            wheel_radius_scale=self.wheel_radius_scale * other.wheel_radius_scale,
            track_width_scale=self.track_width_scale * other.track_width_scale,
            camera_pitch_offset_deg=self.camera_pitch_offset_deg + other.camera_pitch_offset_deg,
            camera_yaw_offset_deg=self.camera_yaw_offset_deg + other.camera_yaw_offset_deg,
            camera_z_offset=self.camera_z_offset + other.camera_z_offset,
        )


@dataclass(frozen=True)
class CameraTruth:
    """The simulated camera: image size [px], pinhole focal lengths and principal point [px],
    Brown-Conrady distortion (k1, k2, p1, p2, k3), optical centre in base_link [m], pitch (down
    positive) and yaw (CCW) of the optical axis [rad]."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion: tuple[float, float, float, float, float]
    position: tuple[float, float, float]
    pitch: float
    yaw: float

    @staticmethod
    def from_description(c: CameraModelParams, override: TruthOverride | None = None) -> CameraTruth:
        """The described camera (focal lengths from the field of view), changed by `override`."""
        o = override or TruthOverride()
        return CameraTruth(
            width=c.width,
            height=c.height,
            fx=0.5 * c.width / math.tan(math.radians(0.5 * c.hfov_deg)),
            fy=0.5 * c.height / math.tan(math.radians(0.5 * c.vfov_deg)),
            cx=0.5 * (c.width - 1),
            cy=0.5 * (c.height - 1),
            distortion=(c.k1, c.k2, c.p1, c.p2, c.k3),
            position=(c.x, c.y, c.z + o.camera_z_offset),
            pitch=math.radians(c.pitch_deg + o.camera_pitch_offset_deg),
            yaw=math.radians(c.yaw_deg + o.camera_yaw_offset_deg),
        )


@dataclass(frozen=True)
class RobotTruth:
    """The simulated robot in SI units: footprint (length along x, width along y, centred on the
    pose) [m], wheel track and radius [m], gear ratio [motor turns per wheel turn], motor mounting
    signs [left, right], the ultrasonic mounts, the camera (None: the robot has none)."""

    length: float
    width: float
    track_width: float
    wheel_radius: float
    gear_ratio: float
    motor_directions: tuple[int, int]
    ultrasonic: tuple[UltrasonicMount, ...]
    camera: CameraTruth | None
    override: TruthOverride

    @property
    def circumscribed_radius(self) -> float:
        """Centre to footprint corner [m]."""
        return math.hypot(0.5 * self.length, 0.5 * self.width)

    @staticmethod
    def from_description(description: RobotDescription | None = None, override: TruthOverride | None = None) -> RobotTruth:
        """The robot as described (default: robotd's default description), changed by `override`."""
        d = description or RobotDescription()
        o = override or TruthOverride()
        body = d.body
        camera = CameraTruth.from_description(d.camera, o) if d.camera_enabled else None
        return RobotTruth(
            length=body.length,
            width=body.width,
            track_width=body.track_width * o.track_width_scale,
            wheel_radius=d.transmission.wheel_radius * o.wheel_radius_scale,
            gear_ratio=d.transmission.gear_ratio,
            motor_directions=(d.transmission.direction_left, d.transmission.direction_right),
            ultrasonic=tuple(d.ultrasonic),
            camera=camera,
            override=o,
        )
