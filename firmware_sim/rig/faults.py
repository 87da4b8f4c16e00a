"""Faults the rig can switch on its twins, as validated specs with a one-line text form.

Text form (the CLI's ``--fault``)::

    KIND[:TARGET][=VALUE][@START[-END]]

    can_loss=0.3                 lose 30 % of the CAN frames in both directions
    can_loss:rx=0.5              ... only frames to the twin
    can_delay:tx=0.05            delay frames from the twin by 50 ms
    can_silent:left@5-10         the left node sends and hears nothing from t = 5 s to 10 s
    motor_error:right@3          MOTOR_FAILED on the right axis at t = 3 s (VALUE: other bits)
    serial_garbage:front_left=0.5    garbage bursts before half the frames of one sensor
    serial_bad_checksum=0.2      a wrong SUM byte in 20 % of the frames of every sensor
    serial_stop:left@2-4         the left sensor sends nothing from 2 s to 4 s
    serial_stick:all=800         every sensor repeats 800 mm
    camera=frozen@6              the stream repeats one picture from t = 6 s ("lost", "stalled",
                                 "resized": frames at half the camera model's size)

Times are the rig's clock (the World's simulated time, which runs in real time: see rig.py) in
seconds. Without ``@`` a fault is on from the start; without END it stays on. Hyphens in KIND are
accepted for underscores. A motor error is an event (the host clears it with Clear_Errors), so it
takes no END.
"""

from __future__ import annotations

import math
from typing import Literal, get_args

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from hal.motors.odrive_protocol import AxisError

FaultKind = Literal[
    "can_loss",
    "can_delay",
    "can_silent",
    "motor_error",
    "serial_garbage",
    "serial_bad_checksum",
    "serial_stop",
    "serial_stick",
    "camera",
]
FAULT_KINDS: tuple[str, ...] = get_args(FaultKind)
CAN_DIRECTIONS = ("rx", "tx", "both")
WHEEL_TARGETS = ("left", "right", "both")
CAMERA_MODES = ("none", "frozen", "lost", "stalled", "resized")

_DEFAULT_TARGET = {
    "can_loss": "both",
    "can_delay": "both",
    "can_silent": "both",
    "motor_error": "both",
    "serial_garbage": "all",
    "serial_bad_checksum": "all",
    "serial_stop": "all",
    "serial_stick": "all",
    "camera": "camera",
}


class FaultError(ValueError):
    """A fault spec that cannot be parsed or does not fit the rig (names what is wrong)."""


class FaultSpec(BaseModel):
    """One fault: what, on which part, how strong, and when (rig time [s]).

    target: CAN direction (rx | tx | both) for can_loss / can_delay; wheel (left | right | both)
    for can_silent / motor_error; sensor name or "all" for serial_*; ignored for camera.
    value: fraction [0, 1] (can_loss, serial_garbage, serial_bad_checksum), delay [s] (can_delay),
    axis error bits (motor_error; default MOTOR_FAILED), distance [mm] (serial_stick), a stream
    fault name (camera: frozen | lost | stalled); none for can_silent and serial_stop.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    kind: FaultKind
    target: str = ""
    value: float | str | None = None
    start: float = Field(0.0, ge=0.0, description="switched on at this rig time [s]")
    end: float | None = Field(None, description="switched off at this rig time [s]; None: stays on")

    @model_validator(mode="after")
    def _check(self) -> FaultSpec:
        target = self.target or _DEFAULT_TARGET[self.kind]
        object.__setattr__(self, "target", target)
        kind, value = self.kind, self.value
        if not math.isfinite(self.start):
            raise ValueError(f"{kind}: start must be a finite time [s]")
        if self.end is not None and not (math.isfinite(self.end) and self.end > self.start):
            raise ValueError(f"{kind}: end ({self.end}) must be a finite time after start ({self.start})")
        if kind in ("can_loss", "can_delay") and target not in CAN_DIRECTIONS:
            raise ValueError(f"{kind}: target must be one of {', '.join(CAN_DIRECTIONS)}, got {target!r}")
        if kind in ("can_silent", "motor_error") and target not in WHEEL_TARGETS:
            raise ValueError(f"{kind}: target must be one of {', '.join(WHEEL_TARGETS)}, got {target!r}")
        if kind in ("can_loss", "serial_garbage", "serial_bad_checksum"):
            fraction = _number(kind, value)
            if not 0.0 <= fraction <= 1.0:
                raise ValueError(f"{kind}: value must be a fraction in [0, 1], got {fraction}")
            object.__setattr__(self, "value", fraction)
        elif kind == "can_delay":
            delay = _number(kind, value)
            if not 0.0 <= delay <= 10.0:
                raise ValueError(f"{kind}: value must be a delay in [0, 10] s, got {delay}")
            object.__setattr__(self, "value", delay)
        elif kind == "serial_stick":
            mm = _number(kind, value)
            if not (mm == int(mm) and 0 <= mm <= 0xFFFF):
                raise ValueError(f"{kind}: value must be a whole distance in 0..65535 mm, got {value}")
            object.__setattr__(self, "value", int(mm))
        elif kind == "motor_error":
            bits = int(AxisError.MOTOR_FAILED) if value is None else _number(kind, value)
            if not (bits == int(bits) and 0 < bits < 1 << 32):
                raise ValueError(f"{kind}: value must be axis error bits (a u32 > 0), got {value}")
            if self.end is not None:
                raise ValueError(f"{kind}: an axis error is an event the host clears; it takes no end time")
            object.__setattr__(self, "value", int(bits))
        elif kind == "camera":
            if value not in CAMERA_MODES[1:]:
                raise ValueError(f"camera: value must be one of {', '.join(CAMERA_MODES[1:])}, got {value!r}")
        elif value is not None:  # can_silent, serial_stop
            raise ValueError(f"{kind}: takes no value, got {value!r}")
        return self

    def describe(self) -> str:
        """The spec in its text form (round-trips through `parse_fault`)."""
        text = self.kind if self.kind == "camera" else f"{self.kind}:{self.target}"
        if self.value is not None:
            text += f"={_format_value(self.kind, self.value)}"
        if self.start or self.end is not None:
            text += f"@{self.start:g}" + (f"-{self.end:g}" if self.end is not None else "")
        return text


def _number(kind: str, value: float | str | None) -> float:
    if value is None:
        raise ValueError(f"{kind}: needs a value (KIND[:TARGET]=VALUE)")
    try:
        number = float(int(value, 0)) if isinstance(value, str) and value.lower().startswith("0x") else float(value)
    except ValueError:
        raise ValueError(f"{kind}: value must be a number, got {value!r}") from None
    if not math.isfinite(number):
        raise ValueError(f"{kind}: value must be finite, got {value!r}")
    return number


def _format_value(kind: str, value: float | str) -> str:
    if kind == "motor_error":
        return f"0x{int(value):X}"
    return value if isinstance(value, str) else f"{value:g}"


def parse_fault(text: str) -> FaultSpec:
    """``KIND[:TARGET][=VALUE][@START[-END]]`` -> FaultSpec; FaultError names what is wrong."""
    raw = text.strip()
    body, at, when = raw.partition("@")
    start, end = 0.0, None
    if at:
        first, dash, last = when.partition("-")
        try:
            start = float(first)
            end = float(last) if dash else None
        except ValueError:
            raise FaultError(f"fault {raw!r}: the time after '@' must be START or START-END in seconds") from None
    head, eq, value = body.partition("=")
    kind, colon, target = head.partition(":")
    kind = kind.strip().replace("-", "_")
    if kind not in FAULT_KINDS:
        raise FaultError(f"fault {raw!r}: unknown kind {kind!r}; kinds: {', '.join(FAULT_KINDS)}")
    if colon and not target.strip():
        raise FaultError(f"fault {raw!r}: empty target after ':'")
    try:
        return FaultSpec(kind=kind, target=target.strip(), value=value.strip() if eq else None, start=start, end=end)
    except ValidationError as exc:
        reasons = "; ".join(str(e["msg"]).removeprefix("Value error, ") for e in exc.errors())
        raise FaultError(f"fault {raw!r}: {reasons}") from None


class FaultSchedule:
    """Timed switching: which specs turn on or off as the rig's clock passes their times.

    Not thread-safe on its own (the rig's supervisor thread is its only user).
    """

    def __init__(self, specs: list[FaultSpec] | tuple[FaultSpec, ...] = ()) -> None:
        self._pending_on = sorted(specs, key=lambda s: s.start)
        self._pending_off: list[FaultSpec] = []

    def due(self, now: float) -> list[tuple[FaultSpec, bool]]:
        """(spec, on) switches whose time is <= now [s], in time order; each is returned once."""
        events: list[tuple[float, int, FaultSpec, bool]] = []
        while self._pending_on and self._pending_on[0].start <= now:
            spec = self._pending_on.pop(0)
            events.append((spec.start, 1, spec, True))
            if spec.end is not None:
                self._pending_off.append(spec)
        still_on = []
        for spec in self._pending_off:
            if spec.end is not None and spec.end <= now:
                events.append((spec.end, 0, spec, False))
            else:
                still_on.append(spec)
        self._pending_off = still_on
        events.sort(key=lambda e: (e[0], e[1]))  # at equal times an "off" goes before an "on"
        return [(spec, on) for _, _, spec, on in events]

    @property
    def finished(self) -> bool:
        """Nothing left to switch."""
        return not self._pending_on and not self._pending_off
