"""Configuration of the ultrasonic range sensors: one serial port and one mount pose per sensor.

Frames: mount poses are in base_link (REP-103: x forward, y left, yaw counter-clockwise), metres
and radians. The defaults are the paper's layout (section 5.1: four sensors at the front and on
both sides of the 0.75 m x 0.4 m body) and its range (0.2-4 m).
"""

from __future__ import annotations

import math

from pydantic import BaseModel, ConfigDict, Field, model_validator

from .plausibility import PlausibilityParams


class _Model(BaseModel):
    # allow_inf_nan=False: a NaN mount or range would silently blind a sensor; it is a config error
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class MountPose(_Model):
    """Where a sensor sits on the robot and where its beam axis points, in base_link."""

    x: float = Field(ge=-10, le=10, description="forward offset from the base_link origin [m]")
    y: float = Field(ge=-10, le=10, description="leftward offset from the base_link origin [m]")
    yaw: float = Field(0.0, ge=-math.pi, le=math.pi, description="beam axis, counter-clockwise from x [rad]")


class UltrasonicSensorConfig(_Model):
    """One A02YYUW-style sensor on its own serial port (9600 8N1)."""

    name: str = Field(min_length=1, pattern=r"^[A-Za-z0-9_\-]+$", description="unique sensor name")
    port: str | None = Field(
        None, description="serial device path (e.g. /dev/serial/by-id/...); None: not connected"
    )
    mount: MountPose
    cone_half_angle: float = Field(
        math.radians(15.0), gt=0, lt=math.pi / 2, description="half-angle of the beam cone [rad]"
    )
    min_range: float = Field(0.2, ge=0, description="readings below this are not trusted [m]")
    max_range: float = Field(4.0, gt=0, le=20, description="readings beyond this mean nothing in range [m]")
    stale_after: float = Field(0.5, gt=0, le=60, description="seconds without a frame before the sensor is stale")
    baudrate: int = Field(9600, gt=0, le=4_000_000, description="serial bit rate [bit/s]")

    @model_validator(mode="after")
    def _check_range(self) -> "UltrasonicSensorConfig":
        if self.min_range >= self.max_range:
            raise ValueError(f"min_range ({self.min_range}) must be below max_range ({self.max_range})")
        return self


def paper_layout() -> list[UltrasonicSensorConfig]:
    """The four sensors of the paper's robot: two at the front corners splayed by 15 degrees, one
    on each side, on the 0.75 m x 0.4 m footprint. Ports are left unset (fill them per robot)."""
    half_length, half_width = 0.375, 0.2
    splay = math.radians(15.0)
    return [
        UltrasonicSensorConfig(name="front_left", mount=MountPose(x=half_length, y=0.1, yaw=splay)),
        UltrasonicSensorConfig(name="front_right", mount=MountPose(x=half_length, y=-0.1, yaw=-splay)),
        UltrasonicSensorConfig(name="left", mount=MountPose(x=0.0, y=half_width, yaw=math.pi / 2)),
        UltrasonicSensorConfig(name="right", mount=MountPose(x=0.0, y=-half_width, yaw=-math.pi / 2)),
    ]


class UltrasonicConfig(_Model):
    """The daemon's [ultrasonic] section: every sensor plus the reopen back-off of the ports."""

    sensors: list[UltrasonicSensorConfig] = Field(default_factory=paper_layout)
    reopen_initial: float = Field(0.2, gt=0, le=60, description="first delay before reopening a lost port [s]")
    reopen_max: float = Field(5.0, gt=0, le=600, description="longest delay between reopen attempts [s]")
    read_chunk: int = Field(4096, ge=4, le=1 << 20, description="most bytes read from a port per wake-up")
    plausibility: PlausibilityParams = Field(
        default_factory=PlausibilityParams, description="limits of what a surface and a healthy line can do"
    )

    @model_validator(mode="after")
    def _check(self) -> "UltrasonicConfig":
        names = [s.name for s in self.sensors]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ValueError(f"sensor names must be unique; repeated: {duplicates}")
        if self.reopen_max < self.reopen_initial:
            raise ValueError(f"reopen_max ({self.reopen_max}) must be >= reopen_initial ({self.reopen_initial})")
        return self

    def with_ports(self, ports: dict[str, str]) -> "UltrasonicConfig":
        """A copy with the named sensors' ports replaced (e.g. by a twin's pty paths)."""
        unknown = sorted(set(ports) - {s.name for s in self.sensors})
        if unknown:
            raise ValueError(f"no sensor named {unknown}")
        sensors = [s.model_copy(update={"port": ports.get(s.name, s.port)}) for s in self.sensors]
        return self.model_copy(update={"sensors": sensors})
