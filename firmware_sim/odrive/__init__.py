"""The ODrive twin: two CAN Simple axes (`axis`), on a python-can bus (`twin`), driving a plant
(`plant`: the interface and a first-order motor; `world_plant`: the World's wheels). The codec is
hal.motors.odrive_protocol, shared with the driver."""

from .axis import AxisSettings, OdriveAxis
from .plant import AxisPlant, FirstOrderPlant
from .twin import MotorsSection, OdriveTwin, OdriveTwinConfig, twin_config_for
from .world_plant import WheelWorld, WorldPlant

__all__ = [
    "AxisPlant",
    "AxisSettings",
    "FirstOrderPlant",
    "MotorsSection",
    "OdriveAxis",
    "OdriveTwin",
    "OdriveTwinConfig",
    "WheelWorld",
    "WorldPlant",
    "twin_config_for",
]
