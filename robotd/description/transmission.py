"""The wheel transmission: gear ratio, wheel radius and mounting direction of the two motors.

Inside robotd a wheel is described in SI: rim speed [m/s] (positive drives the robot forward,
REP-103 x), wheel angle [rad] (positive for forward rolling). A motor controller speaks motor
turns and turns/s. For the pair [left, right]:

    motor_turns_per_s = direction * gear_ratio * rim_speed / (2 pi wheel_radius)
    motor_turns       = direction * gear_ratio * wheel_angle / (2 pi)

The conversions below are the driver's (hal.motors); the twin converts with its own code from
these numbers, so a wrong number here shows up as odometry drift against the twin's truth.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
import numpy.typing as npt
from pydantic import BaseModel, ConfigDict, Field

from .body import RobotParams

Direction = Literal[1, -1]

_DEFAULT_WHEEL_RADIUS = RobotParams().wheel_radius


class WheelTransmission(BaseModel):
    """Gear, wheel radius and mounting direction of the two wheels, ordered [left, right].

    The config's [motors.transmission] table.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    gear_ratio: float = Field(1.0, gt=0, description="motor turns per wheel turn")
    wheel_radius: float = Field(_DEFAULT_WHEEL_RADIUS, gt=0, description="wheel radius [m]")
    direction_left: Direction = Field(1, description="+1, or -1 if the left motor is mounted mirrored")
    direction_right: Direction = Field(-1, description="+1, or -1 if the right motor is mounted mirrored")

    @property
    def directions(self) -> npt.NDArray[np.float64]:
        """(2,) [left, right] signs."""
        return np.array([self.direction_left, self.direction_right], dtype=float)

    def rim_speed_to_motor(self, rim_speed: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """(2,) rim speeds [m/s] -> (2,) motor velocities [turns/s]."""
        scale = self.gear_ratio / (2.0 * math.pi * self.wheel_radius)
        return self.directions * scale * np.asarray(rim_speed, dtype=float)

    def motor_to_rim_speed(self, motor_velocity: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """(2,) motor velocities [turns/s] -> (2,) rim speeds [m/s]."""
        scale = 2.0 * math.pi * self.wheel_radius / self.gear_ratio
        return self.directions * scale * np.asarray(motor_velocity, dtype=float)

    def wheel_angle_to_motor(self, wheel_angle: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """(2,) wheel angles [rad] -> (2,) motor positions [turns]."""
        return self.directions * self.gear_ratio * np.asarray(wheel_angle, dtype=float) / (2.0 * math.pi)

    def motor_to_wheel_angle(self, motor_position: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """(2,) motor positions [turns] -> (2,) wheel angles [rad]."""
        return self.directions * 2.0 * math.pi * np.asarray(motor_position, dtype=float) / self.gear_ratio

    def rim_limit_to_motor(self, rim_value: float) -> float:
        """A non-negative rim magnitude [m/s or m/s^2] -> motor magnitude [turns/s or turns/s^2]."""
        return rim_value * self.gear_ratio / (2.0 * math.pi * self.wheel_radius)
