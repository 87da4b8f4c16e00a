"""The whole robot's twin for one scenario (`SimRig`): World + ODrive CAN twin + pty ultrasonic
sensors + MJPEG camera, in real time, with fault switches. See docs/firmware-sim.md."""

from .config import RigConfigError, SimRigConfig, load_robotd_sections
from .faults import FAULT_KINDS, FaultError, FaultSchedule, FaultSpec, parse_fault
from .rig import RigEndpoints, RigTruth, SimRig

__all__ = [
    "FAULT_KINDS",
    "FaultError",
    "FaultSchedule",
    "FaultSpec",
    "RigConfigError",
    "RigEndpoints",
    "RigTruth",
    "SimRig",
    "SimRigConfig",
    "load_robotd_sections",
    "parse_fault",
]
