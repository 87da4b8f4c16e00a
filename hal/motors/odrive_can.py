"""Two ODrive axes over CAN Simple on any python-can bus: the robot's wheel motors.

Frames are read on the asyncio loop: on buses with a file descriptor (socketcan) by a
``loop.add_reader`` callback that takes every frame waiting at each wake-up (python-can's
`can.Notifier` takes one per wake-up, so a control loop that runs late and yields once between
cycles would fall ever further behind the bus and see live nodes as silent); otherwise by a
`can.Notifier` whose reader thread hands frames to the loop. Every received frame goes through
`hal.motors.odrive_protocol.decode`; anything that is not a valid device message for our two
nodes is counted in `health` and dropped:

=========================  ====================================================================
counter                    what
=========================  ====================================================================
heartbeats, encoder_frames good device frames from our nodes
malformed                  bad frames for our nodes (also per kind: ``malformed.wrong_length``,
                           ``malformed.non_finite``, ``malformed.unknown_command``,
                           ``malformed.unexpected_remote``)
other_node_frames          frames for node ids that are not ours (ignored)
other_host_frames          host-side frames for our nodes from another host (ignored)
foreign_frames             29-bit ids (not CAN Simple); bus_error_frames: CAN error frames
heartbeat_lost             transitions of a node into heartbeat loss
send_errors                frames the bus refused; bad_command, command_clamped: command()
listener_errors            exceptions in the frame handler (a bug; the frame is dropped)
receive_errors             the bus refused a read (socketcan reader)
=========================  ====================================================================

The health fault names, per wheel, heartbeat loss, axis errors by name and (while active) an
axis that is not in closed-loop control; health is stale when an encoder stream is older than
`encoder_staleness`.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import can

from .base import (
    WHEELS,
    MotorBusError,
    MotorDriver,
    MotorsState,
    MotorStateError,
    MotorTimeoutError,
    Wheel,
    WheelState,
)
from .config import MotorsConfig
from .odrive_protocol import (
    AxisState,
    BusVoltageCurrent,
    ClearErrors,
    Cmd,
    ControlMode,
    EncoderEstimates,
    Estop,
    GetRequest,
    Heartbeat,
    InputMode,
    MalformedFrame,
    Message,
    SetAxisState,
    SetControllerMode,
    SetInputVel,
    SetLimits,
    axis_error_names,
    axis_state_name,
    decode,
    encode,
)

log = logging.getLogger(__name__)

_INPUT_MODES = {"passthrough": InputMode.PASSTHROUGH, "vel_ramp": InputMode.VEL_RAMP}
_NOTIFIER_POLL_S = 0.05
_MAX_FRAMES_PER_WAKEUP = 1000  # bounds one reader callback (~5 s of both axes' traffic)
_OVERSPEED_FACTOR = 10.0  # an estimate beyond 10x the velocity limit is no wheel's (ODrive trips overspeed at ~1.2x)
_MIN_VELOCITY_BOUND_TURNS = 50.0  # [turns/s] the bound never gets below this, whatever the limit
_MAX_POSITION_TURNS = 1e9  # float32 has no turn-level resolution beyond ~1.7e7 turns anyway


@dataclass
class _AxisTrack:
    """What the driver last heard from one node (motor units, monotonic times)."""

    node_id: int
    heartbeat: Heartbeat | None = None
    heartbeat_time: float | None = None
    heartbeat_seq: int = 0
    position_turns: float | None = None
    velocity_turns: float | None = None
    encoder_time: float | None = None
    bus_voltage: float | None = None
    bus_current: float | None = None
    bus_seq: int = 0
    heartbeat_lost: bool = False
    frame_stamp: float | None = None  # [s] the receive time stamp of the node's last frame
    position_epoch: int = 0  # silences on the bus after which the node spoke again


def _file_descriptor(bus: can.BusABC) -> int | None:
    """The bus's file descriptor for ``loop.add_reader``, or None if it has none (e.g. virtual)."""
    try:
        fd = bus.fileno()
    except NotImplementedError:
        return None
    return fd if isinstance(fd, int) and fd >= 0 else None


def _age(now: float, then: float | None) -> float:
    return math.inf if then is None else now - then


class OdriveCanMotors(MotorDriver):
    """The ODrive CAN Simple backend.

    bus: an already open python-can bus to use instead of opening config.interface/channel
    (tests inject a ``virtual`` bus); the driver does not shut an injected bus down.
    clock: monotonic time source [s].
    """

    def __init__(
        self,
        config: MotorsConfig,
        *,
        bus: can.BusABC | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        super().__init__(config)
        self._injected_bus = bus
        self._bus: can.BusABC | None = None
        self._notifier: can.Notifier | None = None
        self._reader_fd: int | None = None
        self._monitor: asyncio.Task[None] | None = None
        self._clock = clock
        self._news = asyncio.Event()
        self._tracks = {wheel: _AxisTrack(node) for wheel, node in zip(WHEELS, config.node_ids, strict=True)}
        self._wheel_by_node = {node: wheel for wheel, node in zip(WHEELS, config.node_ids, strict=True)}
        self._last_send_error: tuple[float, str] | None = None

    # --- hooks of the lifecycle -------------------------------------------------------------

    async def _configure(self) -> None:
        loop = asyncio.get_running_loop()
        self._news = asyncio.Event()
        self._tracks = {wheel: _AxisTrack(track.node_id) for wheel, track in self._tracks.items()}
        self._bus = self._injected_bus if self._injected_bus is not None else self._open_bus()
        fd = _file_descriptor(self._bus)
        try:
            if fd is not None:
                loop.add_reader(fd, self._drain_bus)
                self._reader_fd = fd
            else:
                self._notifier = can.Notifier(self._bus, [self._on_frame], timeout=_NOTIFIER_POLL_S, loop=loop)
        except ValueError as exc:
            self._close_bus()
            raise MotorBusError(f"cannot read the bus: {exc}") from exc
        self._monitor = loop.create_task(self._monitor_loop(), name="motors-health")
        try:
            await self._wait_until(
                lambda: all(t.heartbeat is not None for t in self._tracks.values()),
                self.config.startup_timeout,
                lambda: "no heartbeat from "
                + ", ".join(f"{w} (node {t.node_id})" for w, t in self._tracks.items() if t.heartbeat is None)
                + f" within {self.config.startup_timeout} s on {self._bus_name()}",
            )
            for track in self._tracks.values():
                assert track.heartbeat is not None
                if track.heartbeat.axis_state == AxisState.CLOSED_LOOP_CONTROL:
                    self.health.count("idled_at_configure")
                    self._send(track.node_id, SetInputVel(0.0, 0.0))
                    self._send(track.node_id, SetAxisState(AxisState.IDLE))
            vel_limit = self.config.transmission.rim_limit_to_motor(self.config.velocity_limit)
            mode = SetControllerMode(ControlMode.VELOCITY_CONTROL, _INPUT_MODES[self.config.input_mode])
            for track in self._tracks.values():
                self._send(track.node_id, mode)
                self._send(track.node_id, SetLimits(vel_limit, self.config.current_limit))
                self._send(track.node_id, SetInputVel(0.0, 0.0))
        except BaseException:
            await self._close()
            raise

    async def _arm(self) -> None:
        for track in self._tracks.values():
            self._send(track.node_id, ClearErrors())
            self._send(track.node_id, SetInputVel(0.0, 0.0))
        seen = {wheel: track.heartbeat_seq for wheel, track in self._tracks.items()}
        for track in self._tracks.values():
            self._send(track.node_id, SetAxisState(AxisState.CLOSED_LOOP_CONTROL))
        try:
            await self._wait_for_axis_state(AxisState.CLOSED_LOOP_CONTROL, seen, require_no_error=True)
        except MotorTimeoutError:
            self._idle_all_best_effort()
            raise

    async def _disarm(self) -> None:
        seen = {wheel: track.heartbeat_seq for wheel, track in self._tracks.items()}
        self._idle_all_best_effort()
        await self._wait_for_axis_state(AxisState.IDLE, seen, require_no_error=False)

    def _send_velocity(self, left: float, right: float) -> None:
        motor = self.config.transmission.rim_speed_to_motor((left, right))
        for track, velocity in zip(self._tracks.values(), motor, strict=True):
            self._try_send(track.node_id, SetInputVel(float(velocity), 0.0))

    def _send_estop(self) -> None:
        for track in self._tracks.values():
            self._try_send(track.node_id, Estop())

    async def _shutdown(self, was_active: bool) -> None:
        if was_active:
            self._idle_all_best_effort()
        await self._close()

    # --- public extras ----------------------------------------------------------------------

    async def read_bus_voltage_current(self, wheel: Wheel) -> tuple[float, float]:
        """Ask one axis for its DC bus voltage [V] and current [A] (Get_Bus_Voltage_Current)."""
        self._require("inactive", "active", action="read_bus_voltage_current()")
        track = self._tracks[wheel]
        seen = track.bus_seq
        self._send(track.node_id, GetRequest(Cmd.GET_BUS_VOLTAGE_CURRENT))
        await self._wait_until(
            lambda: track.bus_seq > seen,
            self.config.state_timeout,
            lambda: f"no bus voltage/current answer from {wheel} (node {track.node_id})",
        )
        assert track.bus_voltage is not None and track.bus_current is not None
        return track.bus_voltage, track.bus_current

    def state(self) -> MotorsState:
        now = self._clock()
        self._evaluate_health(now)
        wheels = self._wheel_states(now)
        return MotorsState(
            lifecycle=self.lifecycle,
            left=wheels[0],
            right=wheels[1],
            command=self._command,
            health=self.health.snapshot(now),
        )

    # --- receiving --------------------------------------------------------------------------

    def _drain_bus(self) -> None:
        """The bus's socket is readable: handle every frame waiting (bounded), not just one."""
        bus = self._bus
        if bus is None:
            return
        for _ in range(_MAX_FRAMES_PER_WAKEUP):
            try:
                frame = bus.recv(0.0)
            except can.CanError as exc:
                self.health.count("receive_errors")
                log.warning("motors: reading %s failed: %s", self._bus_name(), exc)
                return
            if frame is None:
                return
            self._on_frame(frame)

    def _on_frame(self, frame: can.Message) -> None:
        try:
            self._handle_frame(frame)
        except Exception:  # a bug must not stop the reader; the frame is dropped and counted
            self.health.count("listener_errors")
            log.exception("motors: frame handler failed on %s", frame)

    def _handle_frame(self, frame: can.Message) -> None:
        now = self._clock()
        try:
            decoded = decode(frame)
        except MalformedFrame as bad:
            if bad.kind == "error_frame":
                self.health.count("bus_error_frames")
            elif bad.kind == "extended_id":
                self.health.count("foreign_frames")
            elif bad.node_id not in self._wheel_by_node:
                self.health.count("other_node_frames")
            else:
                self.health.count("malformed")
                self.health.count(f"malformed.{bad.kind}")
            return
        wheel = self._wheel_by_node.get(decoded.node_id)
        if wheel is None:
            self.health.count("other_node_frames")
            return
        message = decoded.message
        if message.SENDER != "device":
            self.health.count("other_host_frames")
            return
        track = self._tracks[wheel]
        self._note_silence(track, float(frame.timestamp) if frame.timestamp > 0 else now)
        if isinstance(message, Heartbeat):
            self.health.count("heartbeats")
            track.heartbeat = message
            track.heartbeat_time = now
            track.heartbeat_seq += 1
            self._evaluate_health(now)
        elif isinstance(message, EncoderEstimates):
            if not self._plausible_estimate(message):
                self.health.count("malformed")
                self.health.count("malformed.implausible_encoder")
                return
            self.health.count("encoder_frames")
            track.position_turns = message.position
            track.velocity_turns = message.velocity
            track.encoder_time = now
            if all(_age(now, t.encoder_time) <= self.config.encoder_staleness for t in self._tracks.values()):
                self.health.mark_update(now)
        elif isinstance(message, BusVoltageCurrent):
            track.bus_voltage = message.voltage
            track.bus_current = message.current
            track.bus_seq += 1
        self._notify()

    def _note_silence(self, track: _AxisTrack, stamp: float) -> None:
        """A node that was silent on the bus for longer than the heartbeat timeout may have
        restarted (an ODrive's position estimate then starts over): a new position epoch, and the
        old position is forgotten. Measured on the frames' receive time stamps (the kernel's on
        SocketCAN), so frames that waited in the socket while this process was stalled are no
        silence: the node kept counting and its positions stay comparable."""
        last, track.frame_stamp = track.frame_stamp, stamp
        if last is not None and stamp - last > self.config.heartbeat_timeout:
            track.position_epoch += 1
            track.position_turns = track.velocity_turns = track.encoder_time = None
            self.health.count("node_silences")

    def _plausible_estimate(self, message: EncoderEstimates) -> bool:
        """An estimate a wheel can give: |velocity| within _OVERSPEED_FACTOR times the configured
        velocity limit (in motor turns/s) and |position| below _MAX_POSITION_TURNS. A float32
        frame can carry 3e38 turns/s; odometry must never integrate that."""
        limit = _OVERSPEED_FACTOR * abs(self.config.transmission.rim_limit_to_motor(self.config.velocity_limit))
        return abs(message.velocity) <= max(limit, _MIN_VELOCITY_BOUND_TURNS) and abs(message.position) <= _MAX_POSITION_TURNS

    # --- health -----------------------------------------------------------------------------

    async def _monitor_loop(self) -> None:
        period = 0.5 * min(self.config.heartbeat_timeout, self.config.encoder_staleness)
        while True:
            await asyncio.sleep(period)
            self._evaluate_health(self._clock())

    def _evaluate_health(self, now: float) -> None:
        if self.lifecycle not in ("inactive", "active"):
            return
        reasons: list[str] = []
        for wheel, track in self._tracks.items():
            age = _age(now, track.heartbeat_time)
            if age > self.config.heartbeat_timeout:
                if not track.heartbeat_lost:
                    track.heartbeat_lost = True
                    self.health.count("heartbeat_lost")
                heard = "never heard" if age == math.inf else f"silent for {age:.2f} s"
                reasons.append(f"heartbeat lost: {wheel} (node {track.node_id}) {heard}")
                continue
            track.heartbeat_lost = False
            assert track.heartbeat is not None
            if track.heartbeat.axis_error:
                names = ", ".join(axis_error_names(track.heartbeat.axis_error, self.config.watchdog_error_bit))
                reasons.append(f"{wheel} axis error: {names}")
            elif self.lifecycle == "active" and track.heartbeat.axis_state != AxisState.CLOSED_LOOP_CONTROL:
                reasons.append(f"{wheel} axis not armed: {axis_state_name(track.heartbeat.axis_state)}")
        if self._last_send_error is not None and now - self._last_send_error[0] <= self.config.heartbeat_timeout:
            reasons.append(f"send failing: {self._last_send_error[1]}")
        if reasons:
            self.health.set_fault("; ".join(reasons))
        else:
            self.health.clear_fault()

    def _wheel_states(self, now: float) -> list[WheelState]:
        tracks = [self._tracks[wheel] for wheel in WHEELS]
        transmission = self.config.transmission
        nan = math.nan
        positions = transmission.motor_to_wheel_angle([nan if t.position_turns is None else t.position_turns for t in tracks])
        velocities = transmission.motor_to_rim_speed([nan if t.velocity_turns is None else t.velocity_turns for t in tracks])
        states = []
        for track, position, velocity in zip(tracks, positions, velocities, strict=True):
            heartbeat = track.heartbeat
            error = heartbeat.axis_error if heartbeat else 0
            states.append(
                WheelState(
                    node_id=track.node_id,
                    position=None if math.isnan(position) else float(position),
                    velocity=None if math.isnan(velocity) else float(velocity),
                    axis_state=axis_state_name(heartbeat.axis_state) if heartbeat else "UNKNOWN",
                    axis_state_code=heartbeat.axis_state if heartbeat else None,
                    axis_error=error,
                    axis_errors=axis_error_names(error, self.config.watchdog_error_bit),
                    heartbeat_age=_age(now, track.heartbeat_time),
                    encoder_age=_age(now, track.encoder_time),
                    bus_voltage=track.bus_voltage,
                    bus_current=track.bus_current,
                    position_epoch=track.position_epoch,
                )
            )
        return states

    # --- waiting ----------------------------------------------------------------------------

    def _notify(self) -> None:
        news, self._news = self._news, asyncio.Event()
        news.set()

    async def _wait_until(self, done: Callable[[], bool], timeout: float, why: Callable[[], str]) -> None:
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout
        while not done():
            remaining = deadline - loop.time()
            if remaining <= 0:
                raise MotorTimeoutError(why())
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._news.wait(), remaining)

    async def _wait_for_axis_state(self, state: AxisState, seen: dict[Wheel, int], *, require_no_error: bool) -> None:
        def reached(wheel: Wheel) -> bool:
            track = self._tracks[wheel]
            hb = track.heartbeat
            return (
                track.heartbeat_seq > seen[wheel]
                and hb is not None
                and hb.axis_state == state
                and not (require_no_error and hb.axis_error)
            )

        def why() -> str:
            parts = []
            for wheel, track in self._tracks.items():
                if reached(wheel):
                    continue
                hb = track.heartbeat
                now_state = axis_state_name(hb.axis_state) if hb else "UNKNOWN"
                errors = axis_error_names(hb.axis_error, self.config.watchdog_error_bit) if hb else ()
                parts.append(f"{wheel} (node {track.node_id}) is {now_state}, errors {list(errors)}")
            return f"axes not in {state.name} within {self.config.state_timeout} s: " + "; ".join(parts)

        await self._wait_until(lambda: all(reached(w) for w in WHEELS), self.config.state_timeout, why)

    # --- sending ----------------------------------------------------------------------------

    def _send(self, node_id: int, message: Message) -> None:
        """Send or raise MotorBusError (lifecycle steps)."""
        if self._bus is None:
            raise MotorStateError("the bus is not open")
        try:
            self._bus.send(encode(node_id, message), timeout=self.config.send_timeout)
        except can.CanError as exc:
            self.health.count("send_errors")
            self._last_send_error = (self._clock(), str(exc))
            raise MotorBusError(f"sending {type(message).__name__} to node {node_id}: {exc}") from exc

    def _try_send(self, node_id: int, message: Message) -> bool:
        """Send, counting a failure instead of raising (cyclic commands, e-stop)."""
        try:
            self._send(node_id, message)
        except MotorBusError:
            return False
        return True

    def _idle_all_best_effort(self) -> None:
        for track in self._tracks.values():
            self._try_send(track.node_id, SetInputVel(0.0, 0.0))
            self._try_send(track.node_id, SetAxisState(AxisState.IDLE))

    # --- bus --------------------------------------------------------------------------------

    def _bus_name(self) -> str:
        return f"{self.config.interface}:{self.config.channel}"

    def _open_bus(self) -> can.BusABC:
        cfg = self.config
        options: dict[str, Any] = dict(cfg.bus_options)  # interface-specific keywords, not in can.Bus's signature
        try:
            return can.Bus(interface=cfg.interface, channel=cfg.channel, bitrate=cfg.bitrate, **options)
        except (can.CanError, ImportError, OSError, ValueError) as exc:
            raise MotorBusError(f"cannot open CAN bus {self._bus_name()}: {exc}") from exc

    async def _close(self) -> None:
        if self._monitor is not None:
            self._monitor.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._monitor
            self._monitor = None
        if self._reader_fd is not None:
            asyncio.get_running_loop().remove_reader(self._reader_fd)
            self._reader_fd = None
        if self._notifier is not None:
            self._notifier.stop(timeout=2 * _NOTIFIER_POLL_S + 0.5)
            self._notifier = None
        self._close_bus()

    def _close_bus(self) -> None:
        if self._bus is not None and self._bus is not self._injected_bus:
            self._bus.shutdown()
        self._bus = None
