"""A02YYUW-style ultrasonic range sensors on serial ports: frames, parser, asyncio driver, config."""

from .config import UltrasonicConfig, UltrasonicSensorConfig, paper_layout
from .driver import UltrasonicDriver, UltrasonicPort, UltrasonicReading
from .frame import FrameParser, checksum, encode_frame
from .plausibility import Doubt, Plausibility, PlausibilityParams, Sample, Verdict

__all__ = [
    "Doubt",
    "FrameParser",
    "Plausibility",
    "PlausibilityParams",
    "Sample",
    "UltrasonicConfig",
    "UltrasonicDriver",
    "UltrasonicPort",
    "UltrasonicReading",
    "UltrasonicSensorConfig",
    "Verdict",
    "checksum",
    "encode_frame",
    "paper_layout",
]
