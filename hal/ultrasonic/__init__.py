"""A02YYUW-style ultrasonic range sensors on serial ports: frames, parser, asyncio driver, config."""

from .config import UltrasonicConfig, UltrasonicSensorConfig, paper_layout
from .driver import UltrasonicDriver, UltrasonicPort, UltrasonicReading
from .frame import FrameParser, checksum, encode_frame

__all__ = [
    "FrameParser",
    "UltrasonicConfig",
    "UltrasonicDriver",
    "UltrasonicPort",
    "UltrasonicReading",
    "UltrasonicSensorConfig",
    "checksum",
    "encode_frame",
    "paper_layout",
]
