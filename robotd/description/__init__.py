"""The robot description: what the robot is, as numbers, at the bottom of the house.

Footprint, wheels and limits (`RobotParams`), the wheel transmission (`WheelTransmission`), the
ultrasonic sensors' mounts and cones (`UltrasonicMount`, `MountPose`), the camera's intrinsics,
lens distortion and mount (`CameraModelParams`), and `RobotDescription`, all of them read from a
robotd config by `description_from_config`. Planning, perception, the HAL and the firmware twin
import this package; it imports none of them (pydantic and numpy only). See docs/description.md.
"""

from .body import RobotParams
from .camera import CameraModelParams
from .robot import RobotDescription, description_from_config
from .transmission import Direction, WheelTransmission
from .ultrasonic import ULTRASONIC_MOUNT_KEYS, MountPose, UltrasonicMount, paper_mounts

__all__ = [
    "ULTRASONIC_MOUNT_KEYS",
    "CameraModelParams",
    "Direction",
    "MountPose",
    "RobotDescription",
    "RobotParams",
    "UltrasonicMount",
    "WheelTransmission",
    "description_from_config",
    "paper_mounts",
]
