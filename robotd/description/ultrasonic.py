"""Where the ultrasonic range sensors sit and what their beams cover.

Frames: mount poses are in base_link (REP-103: x forward, y left, yaw counter-clockwise), metres
and radians. The defaults are the paper's layout (section 5.1: four sensors at the front and on
both sides of the 0.75 m x 0.4 m body) and its range (0.2-4 m).
"""

from __future__ import annotations

import math

from pydantic import BaseModel, ConfigDict, Field, model_validator


class MountPose(BaseModel):
    """Where a sensor sits on the robot and where its beam axis points, in base_link."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    x: float = Field(ge=-10, le=10, description="forward offset from the base_link origin [m]")
    y: float = Field(ge=-10, le=10, description="leftward offset from the base_link origin [m]")
    yaw: float = Field(0.0, ge=-math.pi, le=math.pi, description="beam axis, counter-clockwise from x [rad]")


class UltrasonicMount(BaseModel):
    """One range sensor as the robot carries it: name, mount pose, beam cone and range limits.

    The geometry part of one [[ultrasonic.sensors]] entry (hal.ultrasonic's sensor config adds the
    serial port and its timing). A NaN mount or range would silently blind the sensor: non-finite
    values are refused.
    """

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    name: str = Field(min_length=1, pattern=r"^[A-Za-z0-9_\-]+$", description="unique sensor name")
    mount: MountPose
    cone_half_angle: float = Field(
        math.radians(15.0), gt=0, lt=math.pi / 2, description="half-angle of the beam cone [rad]"
    )
    min_range: float = Field(0.2, ge=0, description="readings below this are not trusted [m]")
    max_range: float = Field(4.0, gt=0, le=20, description="readings beyond this mean nothing in range [m]")

    @model_validator(mode="after")
    def _check_range(self) -> UltrasonicMount:
        if self.min_range >= self.max_range:
            raise ValueError(f"min_range ({self.min_range}) must be below max_range ({self.max_range})")
        return self


#: keys of an [[ultrasonic.sensors]] entry that describe the robot (the rest are the driver's)
ULTRASONIC_MOUNT_KEYS = tuple(UltrasonicMount.model_fields)


def paper_mounts() -> list[UltrasonicMount]:
    """The four sensors of the paper's robot: two at the front corners splayed by 15 degrees, one
    on each side, on the 0.75 m x 0.4 m footprint."""
    half_length, half_width = 0.375, 0.2
    splay = math.radians(15.0)
    return [
        UltrasonicMount(name="front_left", mount=MountPose(x=half_length, y=0.1, yaw=splay)),
        UltrasonicMount(name="front_right", mount=MountPose(x=half_length, y=-0.1, yaw=-splay)),
        UltrasonicMount(name="left", mount=MountPose(x=0.0, y=half_width, yaw=math.pi / 2)),
        UltrasonicMount(name="right", mount=MountPose(x=0.0, y=-half_width, yaw=-math.pi / 2)),
    ]
