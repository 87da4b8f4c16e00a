"""Configuration of the wheel motors, and the wheel <-> motor unit conversion both the driver and
the twin's world adapter use.

Inside robotd a wheel is described in SI: rim speed [m/s] (positive drives the robot forward,
REP-103 x), wheel angle [rad] (positive for forward rolling). The motor controller speaks motor
turns and turns/s. `WheelTransmission` converts between the two for the pair [left, right]:

    motor_turns_per_s = direction * gear_ratio * rim_speed / (2 pi wheel_radius)
    motor_turns       = direction * gear_ratio * wheel_angle / (2 pi)
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
import numpy.typing as npt
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from robotd.planning.params import RobotParams

from .odrive_protocol import MAX_NODE_ID, WATCHDOG_ERROR_BIT_0_5

_ROBOT = RobotParams()

Direction = Literal[1, -1]


class WheelTransmission(BaseModel):
    """Gear, wheel radius and mounting direction of the two wheels, ordered [left, right]."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    gear_ratio: float = Field(1.0, gt=0, description="motor turns per wheel turn")
    wheel_radius: float = Field(_ROBOT.wheel_radius, gt=0, description="wheel radius [m]")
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


class MotorsConfig(BaseModel):
    """The `[motors]` configuration: bus, node ids, wheel transmission, limits, timeouts.

    SI units at this level ([m/s], [m/s^2], [A], [s]); the driver converts to motor turns.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    backend: str = Field("odrive_can", description="driver backend name (see hal.motors.base.BACKENDS)")
    interface: str = Field(
        "socketcan", min_length=1, description='python-can interface: "socketcan", "virtual", or any other'
    )
    channel: str = Field("can0", min_length=1, description="python-can channel, e.g. can0, vcan0, a virtual name")
    bitrate: int = Field(250_000, gt=0, le=8_000_000, description="CAN bit rate [bit/s] (interfaces that set it)")
    bus_options: dict[str, str | int | float | bool] = Field(
        default_factory=dict, description="extra keyword arguments for can.Bus (interface specific)"
    )
    node_id_left: int = Field(0, ge=0, le=MAX_NODE_ID, description="CAN Simple node id of the left axis")
    node_id_right: int = Field(1, ge=0, le=MAX_NODE_ID, description="CAN Simple node id of the right axis")
    transmission: WheelTransmission = Field(default_factory=WheelTransmission)
    velocity_limit: float = Field(
        _ROBOT.wheel_speed_max, gt=0, description="rim speed limit [m/s]: commands are clamped, Set_Limits sent"
    )
    current_limit: float = Field(10.0, gt=0, description="motor current limit [A] (Set_Limits)")
    input_mode: Literal["passthrough", "vel_ramp"] = Field(
        "passthrough", description="ODrive input mode: passthrough, or vel_ramp (the ODrive ramps)"
    )
    vel_ramp_rate: float = Field(
        _ROBOT.wheel_accel_max,
        gt=0,
        description="rim acceleration of vel_ramp [m/s^2]; CAN Simple 0.5.x cannot set it: configure it on "
        "the ODrive (controller.config.vel_ramp_rate, in turns/s^2), the twin takes it from here",
    )
    heartbeat_timeout: float = Field(0.3, gt=0, description="no heartbeat for this long -> fault [s]")
    encoder_staleness: float = Field(0.1, gt=0, description="no encoder estimate for this long -> stale [s]")
    startup_timeout: float = Field(1.0, gt=0, description="configure(): wait this long for heartbeats [s]")
    state_timeout: float = Field(0.5, gt=0, description="wait this long for an axis state to be confirmed [s]")
    send_timeout: float = Field(0.01, gt=0, description="per-frame send timeout [s] (socketcan treats None as 0)")
    watchdog_error_bit: int = Field(
        WATCHDOG_ERROR_BIT_0_5,
        description="axis error bit of WATCHDOG_TIMER_EXPIRED: 0x800 (firmware 0.5.x), 0x01000000 (0.6)",
    )

    @field_validator("watchdog_error_bit")
    @classmethod
    def _single_bit(cls, value: int) -> int:
        if value <= 0 or value >= 1 << 32 or value & (value - 1):
            raise ValueError(f"must be a single bit of a u32, got 0x{value:X}")
        return value

    @model_validator(mode="after")
    def _distinct_nodes(self) -> MotorsConfig:
        if self.node_id_left == self.node_id_right:
            raise ValueError(f"node_id_left and node_id_right must differ (both {self.node_id_left})")
        return self

    @property
    def node_ids(self) -> tuple[int, int]:
        """(left, right) node ids."""
        return self.node_id_left, self.node_id_right
