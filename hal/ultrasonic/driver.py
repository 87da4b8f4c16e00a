"""Asyncio driver for A02YYUW-style ultrasonic sensors, one serial port per sensor.

Each port is opened with pyserial (9600 8N1, non-blocking) and read from the event loop with
`loop.add_reader` on its file descriptor: the loop wakes up when bytes arrive, reads what is there
and feeds the incremental `FrameParser`. A port that fails (cannot be opened, EIO on read, device
unplugged) is closed, counted, marked as a fault in its `Health`, and reopened with exponential
back-off. Nothing a device sends can raise out of the reader callback.

Readings are converted to SI at this boundary: `UltrasonicReading.range_m` in metres, or None when
the sensor reported something outside [min_range, max_range] ("nothing in range", never an obstacle
at the limit). Times are `time.monotonic()` seconds (or the injected clock's).
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
import warnings
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Literal

import serial

from hal.component import Component, ComponentState, Lifecycle
from hal.health import Health

from .config import UltrasonicConfig, UltrasonicSensorConfig
from .frame import FrameParser
from .plausibility import Doubt, Plausibility, PlausibilityParams, Sample, Verdict

ReadingStatus = Literal["ok", "beyond_max", "below_min"]

# Which FrameParser counters are mirrored into Health under which key.
_PARSER_COUNTERS = ("bad_checksum", "skipped_bytes")
# The doubts the port's own checker decides (the camera cross-check is set from outside).
_OWN_DOUBTS = tuple(d for d in Doubt if d is not Doubt.CAMERA_DISAGREES)


@dataclass(frozen=True)
class UltrasonicReading:
    """One decoded frame of one sensor.

    range_m: distance along the beam [m], or None when the raw value is outside the configured
    range; status says which side (beyond_max: nothing within max_range; below_min: something in
    the blind zone or a spurious echo, i.e. no usable information). raw_mm: the frame's value [mm].
    stamp: clock time [s] at which the frame was read.
    """

    name: str
    range_m: float | None
    raw_mm: int
    stamp: float
    status: ReadingStatus

    @property
    def perception_range(self) -> float:
        """The value perception takes: metres if in range, inf for nothing within max_range,
        nan for a blind-zone reading (no information: no points and no free space)."""
        if self.range_m is not None:
            return self.range_m
        return math.inf if self.status == "beyond_max" else math.nan


class UltrasonicPort:
    """One sensor on one serial port, read from an asyncio loop.

    `health` counters: updates (good frames), bad_checksum, skipped_bytes, below_min, beyond_max,
    opens, open_failures, read_errors, held (a jump away waiting for confirmation),
    rejected_implausible (readings the plausibility checker refused). `health.fault` holds the
    reason while the port is down; `health.degraded_reason()` why its data is doubted
    (hal.ultrasonic.plausibility). `latest` is the newest *accepted* reading.
    """

    def __init__(
        self,
        config: UltrasonicSensorConfig,
        *,
        reopen_initial: float = 0.2,
        reopen_max: float = 5.0,
        read_chunk: int = 4096,
        clock: Callable[[], float] = time.monotonic,
        plausibility: PlausibilityParams | None = None,
    ) -> None:
        self.config = config
        self.health = Health(name=f"ultrasonic.{config.name}", stale_after=config.stale_after)
        self.parser = FrameParser()
        m = config.mount
        self.checker = Plausibility(plausibility or PlausibilityParams(), (m.x, m.y, m.yaw))
        self._held: tuple[Sample, UltrasonicReading] | None = None
        self.latest: UltrasonicReading | None = None
        self._reopen_initial = reopen_initial
        self._reopen_max = reopen_max
        self._backoff = reopen_initial
        self._read_chunk = read_chunk
        self._clock = clock
        self._serial: serial.Serial | None = None
        self._fd: int | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._reopen_handle: asyncio.TimerHandle | None = None
        self._reported: Counter[str] = Counter()
        self._closed = False

    # ---------------------------------------------------------------- lifecycle
    def start(self, loop: asyncio.AbstractEventLoop | None = None) -> None:
        """Open the port and start reading on the loop (the running loop if None)."""
        if self._loop is not None:
            return
        self._loop = loop or asyncio.get_running_loop()
        self._closed = False
        self._open()

    def close(self) -> None:
        """Stop reading and close the port. Idempotent."""
        self._closed = True
        if self._reopen_handle is not None:
            self._reopen_handle.cancel()
            self._reopen_handle = None
        self._close_serial()
        self._loop = None

    @property
    def is_open(self) -> bool:
        return self._serial is not None

    @property
    def reopen_delay(self) -> float:
        """The delay before the next reopen attempt if the port fails now [s]."""
        return self._backoff

    # ---------------------------------------------------------------- data path
    def feed(self, data: bytes, now: float | None = None) -> list[UltrasonicReading]:
        """Parse bytes as if they were read from the port at time now; update `latest`.

        The reader callback uses this; so can a simulator that hands over the twin's bytes
        without a pty. Returns the readings decoded from this chunk, oldest first.
        """
        stamp = self._clock() if now is None else now
        decoded = [self._reading(mm, stamp) for mm in self.parser.feed(data)]
        deltas: dict[str, int] = {}
        for key in (*_PARSER_COUNTERS, "frames"):
            deltas[key] = self.parser.counters[key] - self._reported[key]
            self._reported[key] += deltas[key]
            if deltas[key] and key in _PARSER_COUNTERS:
                self.health.count(key, deltas[key])
        self.checker.bytes_seen(stamp, len(data), deltas["skipped_bytes"], deltas["frames"], deltas["bad_checksum"])
        readings: list[UltrasonicReading] = []
        for reading in decoded:
            readings.extend(self._judge(reading))
        if decoded:
            self._backoff = self._reopen_initial
        if readings:
            self.latest = readings[-1]
        self._refresh_doubts(stamp)
        return readings

    def _judge(self, reading: UltrasonicReading) -> list[UltrasonicReading]:
        """The readings the plausibility checker lets through now (a confirmed held one first)."""
        sample = Sample(reading.stamp, reading.perception_range)
        by_sample = {id(sample): reading}
        if self._held is not None:
            by_sample[id(self._held[0])] = self._held[1]
        self._held = None
        out: list[UltrasonicReading] = []
        for judged, verdict in self.checker.judge(sample):
            r = by_sample.get(id(judged), reading)
            if verdict is Verdict.ACCEPT:
                out.append(r)
            elif verdict is Verdict.HOLD:
                self._held = (judged, r)
                self.health.count("held")
            else:
                self.health.count("rejected_implausible")
        return out

    def motion(self, t: float, v: float, w: float) -> None:
        """The robot's twist from odometry at time t [s] (base_link, v [m/s], w [rad/s]); the
        plausibility checks need it (a value frozen while the robot moves, motion-bounded jumps)."""
        self.checker.motion(t, v, w)
        self._refresh_doubts(t)

    def _refresh_doubts(self, now: float) -> None:
        doubts = self.checker.doubts(now)
        for d in _OWN_DOUBTS:
            if d in doubts:
                self.health.set_degraded(d.value, doubts[d])
            else:
                self.health.clear_degraded(d.value)

    def _reading(self, mm: int, stamp: float) -> UltrasonicReading:
        cfg = self.config
        metres = mm / 1000.0
        self.health.mark_update(stamp)
        if metres < cfg.min_range:
            self.health.count("below_min")
            return UltrasonicReading(cfg.name, None, mm, stamp, "below_min")
        if metres > cfg.max_range:
            self.health.count("beyond_max")
            return UltrasonicReading(cfg.name, None, mm, stamp, "beyond_max")
        return UltrasonicReading(cfg.name, metres, mm, stamp, "ok")

    def fresh(self, now: float | None = None) -> UltrasonicReading | None:
        """The latest reading if it is younger than stale_after, else None."""
        r = self.latest
        t = self._clock() if now is None else now
        if r is None or t - r.stamp > self.config.stale_after:
            return None
        return r

    # ---------------------------------------------------------------- port handling
    def _open(self) -> None:
        self._reopen_handle = None
        if self._closed or self._loop is None:
            return
        port = self.config.port
        if port is None:
            self.health.set_fault("no port configured")
            return
        try:
            ser = serial.Serial(
                port,
                self.config.baudrate,
                bytesize=serial.EIGHTBITS,
                parity=serial.PARITY_NONE,
                stopbits=serial.STOPBITS_ONE,
                timeout=0,
                exclusive=True,
            )
            fd = ser.fileno()
            self._loop.add_reader(fd, self._on_readable)
        except (serial.SerialException, OSError, ValueError) as exc:
            self.health.count("open_failures")
            text = str(exc)
            self._fail(text if port in text else f"cannot open {port}: {text}")
            return
        self._serial, self._fd = ser, fd
        self.parser.reset()
        self.checker.restart()
        self._held = None
        self.health.count("opens")
        self.health.clear_fault()

    def _on_readable(self) -> None:
        ser = self._serial
        if ser is None:
            return
        try:
            waiting = ser.in_waiting
            data = ser.read(min(max(waiting, 1), self._read_chunk))
        except (serial.SerialException, OSError) as exc:
            self.health.count("read_errors")
            self._fail(f"read failed on {self.config.port}: {exc}")
            return
        if data:
            self.feed(data)

    def _fail(self, reason: str) -> None:
        """Close the port, record why, and schedule a reopen after the current back-off."""
        self._close_serial()
        self.health.set_fault(reason)
        if self._closed or self._loop is None:
            return
        delay = self._backoff
        self._backoff = min(self._backoff * 2.0, self._reopen_max)
        self._reopen_handle = self._loop.call_later(delay, self._open)

    def _close_serial(self) -> None:
        ser, fd = self._serial, self._fd
        self._serial, self._fd = None, None
        if fd is not None and self._loop is not None:
            with contextlib.suppress(ValueError, OSError):
                self._loop.remove_reader(fd)
        if ser is not None:
            with contextlib.suppress(serial.SerialException, OSError):
                ser.close()
        self.parser.reset()


class UltrasonicDriver(Component):
    """All configured sensors; the daemon reads `readings()` / `ranges()` each cycle.

    The HAL component contract (hal.component): `configure()` opens every port and starts
    reading on the running loop; `activate()` / `deactivate()` change nothing (a sensor streams
    whenever its port is open); `cleanup()` closes the ports (configure() may follow);
    `shutdown()` (idempotent) closes them for good; `async with UltrasonicDriver(cfg) as drv:`.
    `start(loop)` is the synchronous configure + activate for callers without a coroutine;
    `close()` is a deprecated alias of shutdown().
    """

    component_name = "ultrasonic"

    def __init__(self, config: UltrasonicConfig, *, clock: Callable[[], float] = time.monotonic) -> None:
        self.config = config
        self._clock = clock
        self._loop: asyncio.AbstractEventLoop | None = None
        self.ports: dict[str, UltrasonicPort] = {
            s.name: UltrasonicPort(
                s,
                reopen_initial=config.reopen_initial,
                reopen_max=config.reopen_max,
                read_chunk=config.read_chunk,
                clock=clock,
                plausibility=config.plausibility,
            )
            for s in config.sensors
        }

    def start(self, loop: asyncio.AbstractEventLoop | None = None) -> None:
        """Open every port and read on the loop (the running loop if None): configure + activate."""
        self._require_state(Lifecycle.UNCONFIGURED, Lifecycle.INACTIVE, Lifecycle.ACTIVE, action="start()")
        self._open_ports(loop)
        self._lifecycle = Lifecycle.ACTIVE

    def _open_ports(self, loop: asyncio.AbstractEventLoop | None) -> None:
        self._loop = loop or asyncio.get_running_loop()
        for port in self.ports.values():
            port.start(self._loop)

    def _close_ports(self) -> None:
        for port in self.ports.values():
            port.close()

    async def _on_configure(self) -> None:
        self._open_ports(None)

    async def _on_cleanup(self) -> None:
        self._close_ports()

    async def _on_shutdown(self, was: Lifecycle) -> None:
        self._close_ports()

    def close(self) -> None:
        """Deprecated: use `await shutdown()`. Closes every port for good (idempotent)."""
        warnings.warn("UltrasonicDriver.close() is deprecated; use await shutdown()", DeprecationWarning, stacklevel=2)
        self._lifecycle = Lifecycle.FINALIZED
        self._close_ports()

    def state(self) -> ComponentState:
        """Snapshot: lifecycle and the sensors' health (health: name -> Health.snapshot())."""
        t = self._clock()
        return ComponentState(self.component_name, Lifecycle(self._lifecycle),
                              {p.health.name: p.health.snapshot(t) for p in self.ports.values()})

    def readings(self) -> dict[str, UltrasonicReading | None]:
        """The latest reading of every sensor (None if none yet), whatever its age."""
        return {name: port.latest for name, port in self.ports.items()}

    def ranges(self, now: float | None = None) -> dict[str, float]:
        """Per sensor what perception takes: metres, inf (nothing within max_range) or nan
        (stale, never heard, or a blind-zone reading: no information). A degraded sensor's
        "nothing in range" is nan too: a doubted sensor never shows free space (its echoes are
        kept: an obstacle that may not be there is the safe side)."""
        t = self._clock() if now is None else now
        out: dict[str, float] = {}
        for name, port in self.ports.items():
            r = port.fresh(t)
            value = math.nan if r is None else r.perception_range
            if math.isinf(value) and port.health.degraded_reason(t) is not None:
                value = math.nan
            out[name] = value
        return out

    def motion(self, t: float, v: float, w: float) -> None:
        """Hand the robot's twist (base_link, v [m/s], w [rad/s], from odometry) at time t [s] to
        every sensor's plausibility checker; once per control cycle."""
        for port in self.ports.values():
            port.motion(t, v, w)

    def cross_check(self, doubts: Mapping[str, str]) -> None:
        """Doubts from outside the driver, by sensor name (e.g. perception: the camera sees an
        obstacle in this sensor's cone that the sensor does not report); sensors not named are
        cleared of that doubt."""
        for name, port in self.ports.items():
            if name in doubts:
                port.health.set_degraded(Doubt.CAMERA_DISAGREES.value, doubts[name])
            else:
                port.health.clear_degraded(Doubt.CAMERA_DISAGREES.value)

    def degraded(self, now: float | None = None) -> dict[str, str]:
        """Health name -> reason for every sensor whose data is doubted right now."""
        t = self._clock() if now is None else now
        out: dict[str, str] = {}
        for port in self.ports.values():
            reason = port.health.degraded_reason(t)
            if reason is not None:
                out[port.health.name] = reason
        return out

    def health(self) -> list[Health]:
        return [port.health for port in self.ports.values()]

    def health_snapshot(self, now: float | None = None) -> list[dict[str, Any]]:
        t = self._clock() if now is None else now
        return [port.health.snapshot(t) for port in self.ports.values()]
