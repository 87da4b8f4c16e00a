"""Wheel motors: the ODrive CAN Simple codec (`odrive_protocol`, shared with the twin), the
configuration (`config`), the driver interface with its backend registry (`base`) and the ODrive
CAN backend (`odrive_can`). See docs/motors.md."""

from .base import (
    BACKENDS,
    BackendNotFoundError,
    MotorBusError,
    MotorDriver,
    MotorError,
    MotorsState,
    MotorStateError,
    MotorTimeoutError,
    WheelState,
    create_motor_driver,
    load_backend,
)
from .config import MotorsConfig

__all__ = [
    "BACKENDS",
    "BackendNotFoundError",
    "MotorBusError",
    "MotorDriver",
    "MotorError",
    "MotorStateError",
    "MotorTimeoutError",
    "MotorsConfig",
    "MotorsState",
    "WheelState",
    "create_motor_driver",
    "load_backend",
]
