"""The whole robot description, and how it is read from a robotd config.

The description's numbers live where the config has always had them (the format is unchanged):

    [planning.robot]          RobotParams: footprint, wheel track and radius, speed/accel limits
    [motors.transmission]     WheelTransmission: gear ratio, wheel radius, motor directions
    [[ultrasonic.sensors]]    UltrasonicMount: name, mount, cone_half_angle, min/max_range
                              (the entry's other keys, port and timing, are the driver's)
    [camera.model]            CameraModelParams: image size, field of view, distortion, mount

`description_from_config` reads exactly those tables out of a decoded TOML document and ignores
every other key, so both robotd (whose config validation checks the rest) and the firmware twin
(which builds its own truth from these numbers) can use it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, model_validator

from .body import RobotParams
from .camera import CameraModelParams
from .transmission import WheelTransmission
from .ultrasonic import ULTRASONIC_MOUNT_KEYS, UltrasonicMount, paper_mounts


class RobotDescription(BaseModel):
    """One robot: body and limits, transmission, ultrasonic sensors, camera. SI units, base_link."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    body: RobotParams = Field(default_factory=RobotParams)
    transmission: WheelTransmission = Field(default_factory=WheelTransmission)
    ultrasonic: tuple[UltrasonicMount, ...] = Field(default_factory=lambda: tuple(paper_mounts()))
    camera: CameraModelParams = Field(default_factory=CameraModelParams)
    camera_enabled: bool = Field(True, description="the robot has (uses) its camera")

    @model_validator(mode="after")
    def _check(self) -> RobotDescription:
        if not math.isclose(self.body.wheel_radius, self.transmission.wheel_radius):
            raise ValueError(
                f"motors.transmission.wheel_radius = {self.transmission.wheel_radius}: expected "
                f"planning.robot.wheel_radius = {self.body.wheel_radius} (one robot, one wheel radius)"
            )
        names = [s.name for s in self.ultrasonic]
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise ValueError(f"ultrasonic sensor names must be unique; repeated: {repeated}")
        return self


def _table(data: Mapping[str, Any], *keys: str) -> dict[str, Any]:
    current: Any = data
    for key in keys:
        if not isinstance(current, Mapping):
            raise ValueError(f"{'.'.join(keys[: keys.index(key)])}: expected a table")
        current = current.get(key, {})
    if not isinstance(current, Mapping):
        raise ValueError(f"{'.'.join(keys)}: expected a table, got {type(current).__name__}")
    return dict(current)


def description_from_config(data: Mapping[str, Any]) -> RobotDescription:
    """The RobotDescription held by a decoded robotd config (tables absent: the defaults).

    Raises ValueError (or pydantic's ValidationError, a ValueError) naming the key.
    """
    values: dict[str, Any] = {
        "body": _table(data, "planning", "robot"),
        "transmission": _table(data, "motors", "transmission"),
        "camera": _table(data, "camera", "model"),
    }
    camera = _table(data, "camera")
    if "enabled" in camera:
        values["camera_enabled"] = camera["enabled"]
    ultrasonic = _table(data, "ultrasonic")
    if "sensors" in ultrasonic:
        sensors = ultrasonic["sensors"]
        if not isinstance(sensors, list):
            raise ValueError("ultrasonic.sensors: expected an array of tables")
        values["ultrasonic"] = [
            {k: v for k, v in s.items() if k in ULTRASONIC_MOUNT_KEYS} if isinstance(s, Mapping) else s for s in sensors
        ]
    return RobotDescription.model_validate(values)
