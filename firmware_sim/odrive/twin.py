"""The ODrive twin: two simulated axes speaking CAN Simple on a python-can bus.

Any python-can bus works: ``virtual`` in-process next to the driver, ``socketcan`` on vcan0
when the twin runs as its own process. Each `tick(dt)` advances the twin's simulated clock:

1. read every waiting frame; frames for our nodes enter the receive link (fault injection);
2. frames the link lets through feed the node's watchdog and are decoded and applied (answers to
   Get_* requests are queued for sending); malformed frames are counted, never raised;
3. each axis runs its watchdog and input stage; the setpoints go to the plant, which advances;
4. heartbeats (every heartbeat_period) and encoder estimates (every encoder_period) are queued;
5. the transmit link releases what is due onto the bus.

Faults (switchable at run time, from any thread): frame loss and delay per direction, a silent
node (sends nothing, hears nothing: its watchdog expires), an injected axis error (disarms), a
reboot (the axis starts IDLE without errors and its position estimate counts from zero again).
Run `tick` yourself for deterministic tests, or `start()` a thread / ``await run()`` for real time.
"""

from __future__ import annotations

import asyncio
import logging
import math
import threading
import time
from collections import Counter
from typing import Any, Literal

import can
import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from firmware_sim.faults import LossyDelayLink
from hal.motors.odrive_protocol import (
    MAX_NODE_ID,
    WATCHDOG_ERROR_BIT_0_5,
    AxisError,
    ControlMode,
    EncoderEstimates,
    MalformedFrame,
    Message,
    axis_state_name,
    decode,
    encode,
    split_arbitration_id,
)
from robotd.description import RobotParams, WheelTransmission

from .axis import AxisSettings, OdriveAxis
from .plant import AxisPlant

log = logging.getLogger(__name__)

Direction = Literal["rx", "tx", "both"]
_MAX_FRAMES_PER_TICK = 10_000


class OdriveTwinConfig(BaseModel):
    """The twin's parameters, in the ODrive's units (turns, turns/s, seconds)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    node_ids: tuple[int, int] = Field((0, 1), description="node id of plant axis 0 and 1 ([left, right] for the World)")
    heartbeat_period: float = Field(0.1, gt=0, description="heartbeat interval [s] (ODrive default 100 ms)")
    encoder_period: float = Field(0.01, ge=0, description="encoder estimates interval [s]; 0 = not cyclic")
    watchdog_timeout: float = Field(0.5, ge=0, description="axis watchdog [s]; 0 disables it")
    watchdog_error_bit: int = Field(WATCHDOG_ERROR_BIT_0_5, description="0x800 (0.5.x) or 0x01000000 (0.6)")
    vel_limit: float = Field(2.0, gt=0, description="velocity limit until Set_Limits [turns/s]")
    current_limit: float = Field(10.0, gt=0, description="current limit until Set_Limits [A]")
    vel_ramp_rate: float = Field(1.0, gt=0, description="VEL_RAMP rate [turns/s^2]")
    control_mode: int = Field(int(ControlMode.POSITION_CONTROL), description="control mode at power-up")
    bus_voltage: float = Field(24.0, gt=0, description="reported DC bus voltage [V]")
    send_timeout: float = Field(0.01, gt=0, description="per-frame send timeout [s]")
    tick_period: float = Field(0.005, gt=0, description="real-time runner period [s]")
    seed: int = Field(0, description="seed of the frame-loss random numbers")

    @field_validator("node_ids")
    @classmethod
    def _valid_nodes(cls, value: tuple[int, int]) -> tuple[int, int]:
        if value[0] == value[1] or not all(0 <= n <= MAX_NODE_ID for n in value):
            raise ValueError(f"two distinct node ids in 0..{MAX_NODE_ID} expected, got {value}")
        return value

    @model_validator(mode="after")
    def _single_bit(self) -> OdriveTwinConfig:
        bit = self.watchdog_error_bit
        if bit <= 0 or bit >= 1 << 32 or bit & (bit - 1):
            raise ValueError(f"watchdog_error_bit must be a single bit of a u32, got 0x{bit:X}")
        return self

    def axis_settings(self) -> AxisSettings:
        return AxisSettings(
            watchdog_timeout=self.watchdog_timeout,
            watchdog_error_bit=self.watchdog_error_bit,
            vel_limit=self.vel_limit,
            current_limit=self.current_limit,
            vel_ramp_rate=self.vel_ramp_rate,
            control_mode=self.control_mode,
            bus_voltage=self.bus_voltage,
        )


class MotorsSection(BaseModel):
    """What the twin reads of a robotd [motors] section (every other key is the driver's and is
    ignored): the bus, the node ids [left, right], the transmission (robot description), the
    VEL_RAMP rate [rim m/s^2], the watchdog error bit and the send timeout [s]. Validates a TOML
    table or any object with these attributes (e.g. robotd's own MotorsConfig)."""

    model_config = ConfigDict(frozen=True, extra="ignore", from_attributes=True)

    interface: str = Field("socketcan", min_length=1, description="python-can interface")
    channel: str = Field("can0", min_length=1, description="python-can channel")
    node_id_left: int = Field(0, ge=0, le=MAX_NODE_ID)
    node_id_right: int = Field(1, ge=0, le=MAX_NODE_ID)
    transmission: WheelTransmission = Field(default_factory=WheelTransmission)
    vel_ramp_rate: float = Field(RobotParams().wheel_accel_max, gt=0, description="[rim m/s^2]")
    watchdog_error_bit: int = Field(WATCHDOG_ERROR_BIT_0_5)
    send_timeout: float = Field(0.01, gt=0, description="[s]")

    @property
    def node_ids(self) -> tuple[int, int]:
        """(left, right) node ids."""
        return self.node_id_left, self.node_id_right


def twin_config_for(motors: MotorsSection | Any, **overrides: Any) -> OdriveTwinConfig:
    """The twin that matches a robotd [motors] section (a MotorsSection, or anything it validates
    from): node ids [left, right], the VEL_RAMP rate in motor turns/s^2 as the ODrive would be
    configured (from the described wheel radius and gear ratio), the watchdog error bit;
    `overrides` set any other OdriveTwinConfig key."""
    m = motors if isinstance(motors, MotorsSection) else MotorsSection.model_validate(motors)
    t = m.transmission
    values: dict[str, Any] = {
        "node_ids": m.node_ids,
        "vel_ramp_rate": m.vel_ramp_rate * t.gear_ratio / (2.0 * math.pi * t.wheel_radius),
        "watchdog_error_bit": m.watchdog_error_bit,
    }
    values.update(overrides)
    return OdriveTwinConfig.model_validate(values)


class OdriveTwin:
    """Two ODrive axes on `bus`, driving `plant`. The bus stays the caller's (not shut down here)."""

    def __init__(self, bus: can.BusABC, plant: AxisPlant, config: OdriveTwinConfig | None = None) -> None:
        self.config = config or OdriveTwinConfig()
        self.bus = bus
        self.plant = plant
        settings = self.config.axis_settings()
        self.axes = {node: OdriveAxis(node, settings) for node in self.config.node_ids}
        self.rx_link: LossyDelayLink[can.Message] = LossyDelayLink(seed=self.config.seed)
        self.tx_link: LossyDelayLink[can.Message] = LossyDelayLink(seed=self.config.seed + 1)
        self.counters: Counter[str] = Counter()
        self.now = 0.0
        self._silent: set[int] = set()
        self._position_zero = dict.fromkeys(self.config.node_ids, 0.0)  # [turns] plant position at the last boot
        self._next_heartbeat = dict.fromkeys(self.config.node_ids, 0.0)
        self._next_encoder = dict.fromkeys(self.config.node_ids, 0.0)
        self._lock = threading.RLock()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()

    # --- faults -----------------------------------------------------------------------------

    def set_frame_loss(self, fraction: float, direction: Direction = "both") -> None:
        """Lose this fraction [0, 1] of frames to (rx) and/or from (tx) the twin."""
        for link in self._links(direction):
            link.configure(drop_fraction=fraction)

    def set_frame_delay(self, seconds: float, direction: Direction = "both") -> None:
        """Delay frames to and/or from the twin by this many seconds of twin time."""
        for link in self._links(direction):
            link.configure(delay=seconds)

    def set_silent(self, node_id: int, silent: bool = True) -> None:
        """A silent node sends nothing and ignores everything (its watchdog is no longer fed)."""
        with self._lock:
            self._axis(node_id)
            if silent:
                self._silent.add(node_id)
            else:
                self._silent.discard(node_id)

    def inject_axis_error(self, node_id: int, bits: int = int(AxisError.MOTOR_FAILED)) -> None:
        """Set axis error bits and disarm, as a motor failure does (cleared by Clear_Errors)."""
        with self._lock:
            self._axis(node_id).raise_error(bits, motor_flag=bool(bits & AxisError.MOTOR_FAILED))
            self.counters["injected_errors"] += 1

    def reboot(self, node_id: int) -> None:
        """Restart the node's firmware: the axis is IDLE with no errors, its position estimate
        starts again from zero where the wheel stands (silence it first for a boot that takes time)."""
        with self._lock:
            self._axis(node_id)
            self.axes[node_id] = OdriveAxis(node_id, self.config.axis_settings())
            index = self.config.node_ids.index(node_id)
            self._position_zero[node_id] = float(self.plant.positions()[index])
            self.counters["reboots"] += 1

    def _links(self, direction: Direction) -> list[LossyDelayLink[can.Message]]:
        if direction not in ("rx", "tx", "both"):
            raise ValueError(f"direction must be rx, tx or both, got {direction!r}")
        return [link for name, link in (("rx", self.rx_link), ("tx", self.tx_link)) if direction in (name, "both")]

    def _axis(self, node_id: int) -> OdriveAxis:
        try:
            return self.axes[node_id]
        except KeyError:
            raise ValueError(f"no axis with node id {node_id}; the twin has {sorted(self.axes)}") from None

    # --- one step ---------------------------------------------------------------------------

    def tick(self, dt: float) -> None:
        """Advance the twin by dt seconds of its clock (see the module docstring for the order)."""
        with self._lock:
            self.now += max(dt, 0.0)
            now = self.now
            self._receive(now)
            for frame in self.rx_link.pop_due(now):
                self._apply(frame, now)
            setpoints = np.array([self.axes[n].update(dt, now) for n in self.config.node_ids])
            self.plant.set_setpoints(setpoints)
            self.plant.advance(dt)
            self._queue_cyclic(now)
            for frame in self.tx_link.pop_due(now):
                self._put_on_bus(frame)

    def _receive(self, now: float) -> None:
        for _ in range(_MAX_FRAMES_PER_TICK):
            try:
                frame = self.bus.recv(0.0)
            except can.CanError as exc:
                self.counters["receive_errors"] += 1
                log.warning("odrive twin: receive failed: %s", exc)
                return
            if frame is None:
                return
            if frame.is_error_frame or frame.is_extended_id:
                self.counters["foreign_frames"] += 1
                continue
            node_id, _ = split_arbitration_id(frame.arbitration_id)
            if node_id not in self.axes:
                self.counters["other_node_frames"] += 1
                continue
            self.rx_link.push(frame, now)

    def _apply(self, frame: can.Message, now: float) -> None:
        node_id, _ = split_arbitration_id(frame.arbitration_id)
        if node_id in self._silent:
            self.counters["ignored_while_silent"] += 1
            return
        axis = self.axes[node_id]
        axis.feed_watchdog(now)
        try:
            decoded = decode(frame)
        except MalformedFrame as bad:
            self.counters["malformed"] += 1
            self.counters[f"malformed.{bad.kind}"] += 1
            return
        message = decoded.message
        if message.SENDER != "host":
            self.counters["other_device_frames"] += 1
            return
        index = self.config.node_ids.index(node_id)
        position = float(self.plant.positions()[index]) - self._position_zero[node_id]
        velocity = float(self.plant.velocities()[index])
        self.counters["frames_applied"] += 1
        for answer in axis.handle(message, now, position, velocity):
            self._transmit(node_id, answer, now)

    def _queue_cyclic(self, now: float) -> None:
        positions = self.plant.positions()
        velocities = self.plant.velocities()
        for index, node_id in enumerate(self.config.node_ids):
            if now >= self._next_heartbeat[node_id]:
                self._transmit(node_id, self.axes[node_id].heartbeat(), now)
                self._next_heartbeat[node_id] = _next_due(self._next_heartbeat[node_id], self.config.heartbeat_period, now)
            period = self.config.encoder_period
            if period > 0.0 and now >= self._next_encoder[node_id]:
                position = float(positions[index]) - self._position_zero[node_id]
                estimate = EncoderEstimates(position, float(velocities[index]))
                self._transmit(node_id, estimate, now)
                self._next_encoder[node_id] = _next_due(self._next_encoder[node_id], period, now)

    def _transmit(self, node_id: int, message: Message, now: float) -> None:
        if node_id in self._silent:
            self.counters["silenced_frames"] += 1
            return
        self.tx_link.push(encode(node_id, message), now)

    def _put_on_bus(self, frame: can.Message) -> None:
        try:
            self.bus.send(frame, timeout=self.config.send_timeout)
        except can.CanError as exc:
            self.counters["send_errors"] += 1
            log.debug("odrive twin: send failed: %s", exc)
        else:
            self.counters["frames_sent"] += 1

    # --- running in real time ---------------------------------------------------------------

    def start(self) -> OdriveTwin:
        """Run `tick` every tick_period on a daemon thread, with the real elapsed time as dt."""
        if self._thread is not None:
            raise RuntimeError("the twin is already running")
        self._stop.clear()
        self._thread = threading.Thread(target=self._run_thread, name="odrive-twin", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the runner thread (idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None

    def __enter__(self) -> OdriveTwin:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _run_thread(self) -> None:
        period = self.config.tick_period
        last = time.monotonic()
        due = last + period
        while not self._stop.is_set():
            wait = due - time.monotonic()
            if wait > 0.0 and self._stop.wait(wait):
                break
            now = time.monotonic()
            due = _next_due(due, period, now)
            self._safe_tick(now - last)
            last = now

    async def run(self) -> None:
        """The same runner as an asyncio task (cancel it to stop)."""
        loop = asyncio.get_running_loop()
        period = self.config.tick_period
        last = loop.time()
        due = last + period
        while True:
            await asyncio.sleep(max(0.0, due - loop.time()))
            now = loop.time()
            due = _next_due(due, period, now)
            self._safe_tick(now - last)
            last = now

    def _safe_tick(self, dt: float) -> None:
        try:
            self.tick(dt)
        except Exception:
            self.counters["tick_errors"] += 1
            log.exception("odrive twin: tick failed")

    # --- introspection ----------------------------------------------------------------------

    def snapshot(self) -> dict[str, Any]:
        """JSON-ready view: time, per node state / errors / setpoints, counters, silent nodes."""
        with self._lock:
            return {
                "time": self.now,
                "silent": sorted(self._silent),
                "axes": {
                    node: {
                        "state": axis_state_name(axis.state),
                        "axis_error": axis.axis_error,
                        "control_mode": axis.control_mode,
                        "input_mode": axis.input_mode,
                        "input_vel": axis.input_vel,
                        "vel_setpoint": axis.vel_setpoint,
                        "vel_limit": axis.vel_limit,
                        "current_limit": axis.current_limit,
                        "counters": dict(axis.counters),
                    }
                    for node, axis in self.axes.items()
                },
                "counters": dict(self.counters),
                "links": {"rx": dict(self.rx_link.counters), "tx": dict(self.tx_link.counters)},
            }


def _next_due(due: float, period: float, now: float) -> float:
    """The next time on the grid due + k*period after now (no catch-up bursts after a stall)."""
    due += period
    if due <= now:
        due += period * (int((now - due) / period) + 1)
    return due
