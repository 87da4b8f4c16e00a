"""SimRig: the whole robot's twin for one scenario, in real time.

What runs while the rig is started (threads, all daemon threads, all joined by `stop`):

- ``odrive-twin`` — the ODrive twin (two CAN Simple axes) on a python-can bus: ``virtual`` with a
  channel name next to an in-process daemon, or ``socketcan`` on vcan0 as its own process. Its
  plant is the World's two wheels. **One clock:** every tick of this thread (``tick_period``,
  10 ms by default) advances the twin by the real elapsed time and, with it, steps the World's
  physics by the same dt with the wheel speeds the axes realise. The World's time is therefore
  wall-clock time since `start` (stalls of this process included: a late tick is a longer step).
- ``rig-supervisor`` — at ``ultrasonic_rate_hz`` (10 Hz): one A02YYUW frame per sensor, ray-cast in
  the World from the true pose, written to the sensor's pty; timed faults switched; events logged
  (axis state changes, collision, goal reached).
- ``camera-twin`` + ``mjpeg-server`` — the World rendered from the camera's mount at
  ``camera_fps`` (10 Hz, 320 x 240 by default), served as MJPEG on 127.0.0.1.

The World is shared: one lock (`lock`) guards every access to it and to the sensor twin, so the
physics step, the ray casts and the camera's snapshot never interleave.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any, Literal, Self

import can
import numpy as np
import numpy.typing as npt

from firmware_sim.camera.twin import CameraTwin, CameraTwinParams
from firmware_sim.odrive import OdriveTwin, WorldPlant, twin_config_for
from firmware_sim.truth import RobotTruth
from firmware_sim.ultrasonic_twin import UltrasonicTwin
from firmware_sim.world import Scenario, World
from hal.motors.odrive_protocol import AxisError, axis_error_names

from .config import SimRigConfig
from .faults import FaultError, FaultSchedule, FaultSpec

log = logging.getLogger("firmware_sim.rig")

Wheel = Literal["left", "right"]
CanDirection = Literal["rx", "tx", "both"]
_JOIN_TIMEOUT = 1.0


@dataclass(frozen=True)
class RigTruth:
    """Ground truth at one instant, world frame (REP-103/105): metres, seconds, radians.

    time: World time [s] since the rig first started; pose: (x, y, yaw); wheel_speeds: realised
    rim speeds [m/s] [left, right]; collided / collision_time: first contact of the footprint
    with an obstacle or the border (latched); min_clearance: smallest footprint clearance so far
    [m] (exact below 0.5 m); goal_distance: pose to goal [m]; goal_reached_time: first time the
    supervisor saw the pose within the goal's tolerance (None: not yet); distance_travelled [m].
    """

    time: float
    pose: tuple[float, float, float]
    wheel_speeds: tuple[float, float]
    collided: bool
    collision_time: float | None
    min_clearance: float
    goal_distance: float
    goal_reached_time: float | None
    distance_travelled: float

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready (infinite clearance becomes None)."""
        out = asdict(self)
        out["pose"] = list(self.pose)
        out["wheel_speeds"] = list(self.wheel_speeds)
        if not math.isfinite(self.min_clearance):
            out["min_clearance"] = None
        return out


@dataclass(frozen=True)
class RigEndpoints:
    """Where a daemon's drivers find this rig: the twin's CAN bus (python-can interface and
    channel), each ultrasonic sensor's pty (name -> path), the camera's MJPEG URL (None: no camera)."""

    can_interface: str
    can_channel: str
    ultrasonic_ports: dict[str, str]
    camera_url: str | None


class _LockedWorldPlant:
    """WorldPlant whose every call holds the rig's World lock (the twin's thread steps the World)."""

    def __init__(self, plant: WorldPlant, lock: threading.RLock) -> None:
        self._plant = plant
        self._lock = lock

    def set_setpoints(self, velocity: npt.NDArray[np.float64]) -> None:
        with self._lock:
            self._plant.set_setpoints(velocity)

    def advance(self, dt: float) -> None:
        with self._lock:
            self._plant.advance(dt)

    def velocities(self) -> npt.NDArray[np.float64]:
        with self._lock:
            return self._plant.velocities()

    def positions(self) -> npt.NDArray[np.float64]:
        with self._lock:
            return self._plant.positions()


class SimRig:
    """A scenario brought to life: World, ODrive twin on CAN, pty sonars, MJPEG camera.

    scenario: a validated Scenario (see firmware_sim.world.random_field.resolve_scenario);
    config: SimRigConfig (the robot as described + rig settings); faults: timed faults switched by
    the rig's clock (FaultSpec; see faults.py). The World is built here with the simulated robot,
    `RobotTruth` from config.description changed by config.truth and the scenario's [truth]
    (`truth`); a bad start pose raises ScenarioError; buses, ptys and sockets are opened by `start` and closed by `stop`. A
    restarted rig keeps its World (time goes on) with fresh twins, ptys and a fresh stream port.
    """

    def __init__(
        self,
        scenario: Scenario,
        config: SimRigConfig | None = None,
        *,
        faults: Sequence[FaultSpec] = (),
        bus_factory: Callable[[str, str], can.BusABC] | None = None,
    ) -> None:
        self.config = config or SimRigConfig()
        self.scenario = scenario
        self.lock = threading.RLock()
        #: the simulated robot: the description's numbers, changed by the rig's and the scenario's overrides
        self.robot = RobotTruth.from_description(self.config.description, self.config.truth.combined(scenario.truth))
        self._world = World(scenario, seed=self.config.seed, robot=self.robot, physics=self.config.physics)
        self._faults = list(faults)
        for spec in self._faults:
            self._check_fault(spec)
        self._bus_factory = bus_factory or (lambda interface, channel: can.Bus(interface=interface, channel=channel))
        self._bus: can.BusABC | None = None
        self._odrive: OdriveTwin | None = None
        self._ultrasonic: UltrasonicTwin | None = None
        self._camera: CameraTwin | None = None
        self._supervisor: threading.Thread | None = None
        self._schedule = FaultSchedule(self._faults)
        self._stop = threading.Event()
        self._state_lock = threading.Lock()  # start/stop
        self._goal_reached_time: float | None = None
        self._logged_collision = False
        self._axis_seen: dict[int, tuple[str, int]] = {}
        self.fault_log: list[tuple[float, str, bool]] = []  # (rig time, spec text, on) as switched

    # ------------------------------------------------------------------ lifecycle
    @property
    def running(self) -> bool:
        return self._supervisor is not None

    def start(self) -> Self:
        """Open the bus, the ptys and the stream; start the threads. Idempotent."""
        with self._state_lock:
            if self._supervisor is not None:
                return self
            cfg = self.config
            self._stop.clear()
            self._schedule = FaultSchedule(self._faults)
            self._axis_seen = {}
            try:
                self._open_twins(cfg)
                self._switch_due_faults()  # the faults due now are in place before anything is sent
                if self._camera is not None:
                    self._camera.start()
            except BaseException:
                self._close_twins()
                raise
            self._supervisor = threading.Thread(target=self._supervise, name="rig-supervisor", daemon=True)
            self._supervisor.start()
            assert self._odrive is not None
            self._odrive.start()
            log.info(
                "rig started: scenario %s, CAN %s:%s nodes %s, ultrasonic %s, camera %s",
                self.scenario.name,
                cfg.bus_interface,
                cfg.bus_channel,
                list(cfg.motors.node_ids),
                self.ultrasonic_ports,
                self._camera.url if self._camera is not None else "disabled",
            )
            return self

    def _open_twins(self, cfg: SimRigConfig) -> None:
        self._bus = self._bus_factory(cfg.bus_interface, cfg.bus_channel)
        twin_cfg = twin_config_for(
            cfg.motors,
            tick_period=cfg.tick_period,
            seed=cfg.seed,
            send_timeout=cfg.motors.send_timeout,
            heartbeat_period=cfg.heartbeat_period,
            encoder_period=cfg.encoder_period,
            watchdog_timeout=cfg.axis_watchdog,
        )
        plant = _LockedWorldPlant(WorldPlant(self._world, self.robot), self.lock)
        self._odrive = OdriveTwin(self._bus, plant, twin_cfg)
        self._ultrasonic = UltrasonicTwin(
            self._world,
            self.robot.ultrasonic,
            rate_hz=cfg.ultrasonic_rate_hz,
            noise=cfg.ultrasonic_noise,
            link_dir=cfg.link_dir,
            seed=cfg.seed,
        )
        if cfg.camera_enabled:
            params = CameraTwinParams(
                camera=cfg.camera_model,
                fps=cfg.camera_fps,
                jpeg_quality=cfg.camera_jpeg_quality,
                port=cfg.camera_port,
                seed=cfg.seed,
            )
            self._camera = CameraTwin(self._world, params, lock=self.lock, camera=self.robot.camera)

    def stop(self) -> None:
        """Stop every thread (joined), close the ptys, the stream's sockets and the bus. Idempotent."""
        with self._state_lock:
            if self._supervisor is None and self._bus is None:
                return
            self._stop.set()
            supervisor, self._supervisor = self._supervisor, None
            if supervisor is not None:
                supervisor.join(_JOIN_TIMEOUT)
                if supervisor.is_alive():
                    log.error("rig stop: the supervisor thread did not end within %.1f s", _JOIN_TIMEOUT)
            self._close_twins()
            log.info("rig stopped: %s", self._truth_text(self.truth()))

    def _close_twins(self) -> None:
        steps: list[tuple[str, Callable[[], None]]] = []
        if self._odrive is not None:
            steps.append(("odrive twin", self._odrive.stop))
        camera = self._camera
        if camera is not None:
            steps.append(("camera twin", lambda: camera.stop(timeout=_JOIN_TIMEOUT)))
        if self._ultrasonic is not None:
            steps.append(("ultrasonic ptys", self._ultrasonic.close))
        if self._bus is not None:
            steps.append(("CAN bus", self._bus.shutdown))
        for name, step in steps:
            try:
                step()
            except Exception:
                log.exception("rig stop: closing the %s failed", name)
        self._odrive = self._camera = self._ultrasonic = None
        self._bus = None

    def __enter__(self) -> Self:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ------------------------------------------------------------------ where things are
    @property
    def world(self) -> World:
        """The World (read it under `lock` while the rig runs)."""
        return self._world

    @property
    def ultrasonic_ports(self) -> dict[str, str]:
        """Sensor name -> pty path to open (the link_dir symlink when configured)."""
        return dict(self._running(self._ultrasonic, "ultrasonic_ports").ports)

    @property
    def camera_url(self) -> str:
        """The MJPEG stream, http://127.0.0.1:<port>/stream (RuntimeError if the camera is disabled)."""
        if not self.config.camera_enabled:
            raise RuntimeError("the rig's camera is disabled (camera_enabled = false)")
        return self._running(self._camera, "camera_url").url

    @property
    def can_bus(self) -> tuple[str, str]:
        """(python-can interface, channel) the twin is on."""
        return self.config.bus_interface, self.config.bus_channel

    @property
    def odrive(self) -> OdriveTwin:
        """The running ODrive twin (snapshot(), counters), for inspection."""
        return self._running(self._odrive, "odrive")

    @property
    def ultrasonic(self) -> UltrasonicTwin:
        """The running ultrasonic twin (counters; call true_ranges() under `lock`), for inspection."""
        return self._running(self._ultrasonic, "ultrasonic")

    @property
    def camera(self) -> CameraTwin:
        """The running camera twin (counters, last_render_ms), for inspection."""
        return self._running(self._camera, "camera")

    def ports(self) -> dict[str, Any]:
        """JSON-ready: where the daemon finds the rig (the ports-file document, see docs)."""
        interface, channel = self.can_bus
        return {
            "schema": "firmware-sim/ports/1",
            "scenario": self.scenario.name,
            "can": {"interface": interface, "channel": channel, "node_ids": list(self.config.motors.node_ids)},
            "ultrasonic": self.ultrasonic_ports,
            "camera_url": self.camera_url if self.config.camera_enabled else None,
        }

    def endpoints(self) -> RigEndpoints:
        """Where the drivers find this running rig: its bus, ptys and stream."""
        interface, channel = self.can_bus
        camera_url = self.camera_url if self.config.camera_enabled else None
        return RigEndpoints(interface, channel, self.ultrasonic_ports, camera_url)

    @staticmethod
    def _running(part: Any, what: str) -> Any:
        if part is None:
            raise RuntimeError(f"{what}: the rig is not started")
        return part

    # ------------------------------------------------------------------ truth
    def truth(self) -> RigTruth:
        """A consistent snapshot of the ground truth (thread-safe)."""
        with self.lock:
            w = self._world
            x, y, yaw = (float(v) for v in w.robot_pose)
            left, right = (float(v) for v in w.wheel_speeds)
            return RigTruth(
                time=w.time,
                pose=(x, y, yaw),
                wheel_speeds=(left, right),
                collided=w.collided,
                collision_time=w.collision_time,
                min_clearance=float(w.min_clearance),
                goal_distance=w.goal_distance(),
                goal_reached_time=self._goal_reached_time,
                distance_travelled=float(w.distance_travelled),
            )

    @staticmethod
    def _truth_text(t: RigTruth) -> str:
        return (
            f"t={t.time:.2f} s pose=({t.pose[0]:.3f}, {t.pose[1]:.3f}, {t.pose[2]:.3f}) "
            f"collided={t.collided} min_clearance={t.min_clearance:.3f} m goal_distance={t.goal_distance:.3f} m"
        )

    # ------------------------------------------------------------------ faults
    def set_can_loss(self, fraction: float, direction: CanDirection = "both") -> None:
        """Lose this fraction [0, 1] of the frames to (rx) and/or from (tx) the twin."""
        self._running(self._odrive, "set_can_loss").set_frame_loss(fraction, direction)

    def set_can_delay(self, seconds: float, direction: CanDirection = "both") -> None:
        """Delay frames to and/or from the twin by this many seconds."""
        self._running(self._odrive, "set_can_delay").set_frame_delay(seconds, direction)

    def set_can_silent(self, wheel: Wheel, silent: bool = True) -> None:
        """The wheel's node sends nothing and hears nothing (its watchdog expires)."""
        self._running(self._odrive, "set_can_silent").set_silent(self._node(wheel), silent)

    def reboot_can_node(self, wheel: Wheel) -> None:
        """The wheel's node restarts: IDLE, no errors, its position estimate from zero again."""
        self._running(self._odrive, "reboot_can_node").reboot(self._node(wheel))

    def inject_motor_error(self, wheel: Wheel, bits: int = int(AxisError.MOTOR_FAILED)) -> None:
        """Set axis error bits on the wheel's axis and disarm it (Clear_Errors clears them)."""
        self._running(self._odrive, "inject_motor_error").inject_axis_error(self._node(wheel), bits)

    def set_serial_fault(self, sensor: str, **changes: Any) -> None:
        """Change fields of a sensor's UltrasonicFaults ("all": every sensor): garbage_rate,
        garbage_length, bad_checksum_rate, split_rate, start_mid_frame, stopped, stuck_mm."""
        twin = self._running(self._ultrasonic, "set_serial_fault")
        names = twin.names if sensor == "all" else [sensor]
        unknown = [n for n in names if n not in twin.faults]
        if unknown:
            raise ValueError(f"no ultrasonic sensor {unknown[0]!r}; sensors: {', '.join(twin.names)}")
        with self.lock:
            for name in names:
                for key, value in changes.items():
                    setattr(twin.faults[name], key, value)

    def set_camera_fault(self, mode: str) -> None:
        """The stream's fault: "none", "frozen", "lost" or "stalled"."""
        self._running(self._camera, "set_camera_fault").set_fault(mode)

    def apply_fault(self, spec: FaultSpec, on: bool = True) -> None:
        """Switch a FaultSpec on (or off: back to normal for that kind and target) now."""
        self._check_fault(spec)
        kind, target, value = spec.kind, spec.target, spec.value
        wheels: list[Wheel] = ["left", "right"] if target == "both" else [target]  # type: ignore[list-item]
        if kind == "can_loss":
            self.set_can_loss(float(value) if on else 0.0, target)  # type: ignore[arg-type]
        elif kind == "can_delay":
            self.set_can_delay(float(value) if on else 0.0, target)  # type: ignore[arg-type]
        elif kind == "can_silent":
            for wheel in wheels:
                self.set_can_silent(wheel, on)
        elif kind == "motor_error":
            if on:
                for wheel in wheels:
                    self.inject_motor_error(wheel, int(value))  # type: ignore[arg-type]
        elif kind == "serial_garbage":
            self.set_serial_fault(target, garbage_rate=float(value) if on else 0.0)  # type: ignore[arg-type]
        elif kind == "serial_bad_checksum":
            self.set_serial_fault(target, bad_checksum_rate=float(value) if on else 0.0)  # type: ignore[arg-type]
        elif kind == "serial_stop":
            self.set_serial_fault(target, stopped=on)
        elif kind == "serial_stick":
            self.set_serial_fault(target, stuck_mm=int(value) if on else None)  # type: ignore[arg-type]
        elif kind == "camera":
            self.set_camera_fault(str(value) if on else "none")
        now = self._world.time
        self.fault_log.append((now, spec.describe(), on))
        log.warning("fault %s: %s at t=%.2f s", "on" if on else "off", spec.describe(), now)

    def _check_fault(self, spec: FaultSpec) -> None:
        names = [s.name for s in self.config.ultrasonic.sensors]
        if spec.kind.startswith("serial_") and spec.target != "all" and spec.target not in names:
            raise FaultError(f"fault {spec.describe()!r}: no ultrasonic sensor {spec.target!r}; sensors: {', '.join(names)}")
        if spec.kind == "camera" and not self.config.camera_enabled:
            raise FaultError(f"fault {spec.describe()!r}: the rig's camera is disabled")

    def _node(self, wheel: Wheel) -> int:
        if wheel not in ("left", "right"):
            raise ValueError(f"wheel must be 'left' or 'right', got {wheel!r}")
        left, right = self.config.motors.node_ids
        return left if wheel == "left" else right

    # ------------------------------------------------------------------ supervisor thread
    def _supervise(self) -> None:
        period = 1.0 / self.config.ultrasonic_rate_hz
        due = time.monotonic()
        while not self._stop.is_set():
            try:
                self._supervise_once()
            except Exception:  # the rig must outlive a bug in one emission
                log.exception("rig supervisor: step failed")
            due += period
            now = time.monotonic()
            if due <= now:  # fell behind (a stalled process): skip the missed slots
                due = now + period - ((now - due) % period)
            if self._stop.wait(due - now):
                break

    def _switch_due_faults(self) -> None:
        for spec, on in self._schedule.due(self._world.time):
            try:
                self.apply_fault(spec, on)
            except (RuntimeError, ValueError) as exc:
                log.error("fault %s could not be switched %s: %s", spec.describe(), "on" if on else "off", exc)

    def _supervise_once(self) -> None:
        ultrasonic, odrive = self._ultrasonic, self._odrive
        self._switch_due_faults()
        if ultrasonic is not None:
            with self.lock:
                ultrasonic.emit()
        truth = self.truth()
        if truth.collided and not self._logged_collision:
            self._logged_collision = True
            log.warning("collision at t=%.2f s: %s", truth.collision_time or truth.time, self._truth_text(truth))
        if self._goal_reached_time is None and truth.goal_distance <= self.scenario.goal.tolerance:
            self._goal_reached_time = truth.time
            log.info("goal reached at t=%.2f s: %s", truth.time, self._truth_text(truth))
        if odrive is not None:
            self._log_axis_changes(odrive.snapshot())

    def _log_axis_changes(self, snapshot: dict[str, Any]) -> None:
        for node, axis in snapshot["axes"].items():
            seen = (axis["state"], int(axis["axis_error"]))
            if self._axis_seen.get(node) != seen:
                self._axis_seen[node] = seen
                errors = ",".join(axis_error_names(seen[1], self.config.motors.watchdog_error_bit)) or "none"
                log.info("axis node %d: state %s, errors %s (t=%.2f s)", node, seen[0], errors, snapshot["time"])
