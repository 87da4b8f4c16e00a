"""Configuration of the wheel motors (the daemon's [motors] section).

The wheel <-> motor unit conversion is the robot description's `WheelTransmission`
(robotd.description: gear ratio, wheel radius, mirrored motors), held here as
``MotorsConfig.transmission``; the driver converts rim speeds [m/s] and wheel angles [rad] to
motor turns with it.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from robotd.description import RobotParams, WheelTransmission

from .odrive_protocol import MAX_NODE_ID, WATCHDOG_ERROR_BIT_0_5

_ROBOT = RobotParams()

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
