"""The daemon's vocabularies as enums: what the robot is doing, how bad an event is, how a run ended.

StrEnum values are the strings of the wire (``state.mode``, ``events.severity``) and of the run
summary (``outcome``), so messages and JSON are unchanged.
"""

from __future__ import annotations

from enum import StrEnum


class Mode(StrEnum):
    """``state.mode``: what the robot is doing, highest priority first in `Daemon._mode`."""

    ESTOP = "estop"
    FAULT = "fault"
    IDLE = "idle"
    STOPPED = "stopped"
    UNREACHABLE = "unreachable"
    GOAL_REACHED = "goal_reached"
    BRAKING = "braking"
    NAVIGATING = "navigating"


class Severity(StrEnum):
    """``events.severity``."""

    INFO = "info"
    WARNING = "warning"
    ERROR = "error"


class Outcome(StrEnum):
    """How a run ended (the summary's ``outcome``; exit status in robotd.service.summary)."""

    REACHED = "reached"
    STOPPED = "stopped"
    INTERRUPTED = "interrupted"
    UNREACHABLE = "unreachable"
    COLLISION = "collision"
    TIMEOUT = "timeout"
