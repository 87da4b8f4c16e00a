"""robotd's daemon: lifecycle and the 10 Hz control loop.

Lifecycle (`Daemon.run`): the configuration is already validated (robotd.service.config) ->
start the simulated robot if ``[sim] enabled`` (SimRig in-process: the drivers are pointed at its
virtual CAN bus, ptys and MJPEG stream) -> open zenoh (telemetry publisher, command server,
optional MCAP recorder) -> configure the HAL (motors: heartbeats, control mode, limits; the
ultrasonic ports; the camera reader) -> wait briefly for first sensor data -> ``READY=1`` ->
the loop, arming the motors when there is a goal (or at once with ``control.activate =
"at_start"``) -> on stop: ``STOPPING=1``, zero the wheels and set the axes IDLE (confirmed),
close the drivers, zenoh, the recorder and the simulator.

One cycle (`_cycle`), on an absolute schedule (robotd.service.loop_timing): read the newest
motor state, ultrasonic ranges and camera frame; odometry from the wheel angles (exact arc,
odom frame); perception (camera floor points + ultrasonic arcs -> tracked obstacles); the safety
policies (stale sensors, motor faults, e-stop); the controller's `step` (the project's only
control path; its global planner runs on a worker thread); the command shaped by the safety
limits and written to the motors (which feeds the ODrive watchdog); telemetry; the systemd
watchdog ping only when the cycle met its deadline. Nothing on the loop blocks: zenoh and the
MCAP recorder work in the publisher's thread, the camera in its reader thread, commands are
decided on the loop through `loop_handler` but applied without awaiting anything.

Frames: odom (REP-105) starting at ``initial_pose`` of the map frame, so map = odom; SI units;
wheel speeds are rim speeds [m/s], [left, right].
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from hal.camera.driver import CameraDriver
from hal.motors.base import MotorError, MotorsState, create_motor_driver
from hal.motors.config import MotorsConfig
from hal.ultrasonic.config import UltrasonicConfig
from hal.ultrasonic.driver import UltrasonicDriver
from robotd.perception.camera_model import CameraModel
from robotd.perception.camera_obstacles import CameraObstacleDetector
from robotd.perception.pipeline import PerceptionPipeline
from robotd.planning.controller import Controller
from robotd.planning.kinematics import wheels_to_twist
from robotd.planning.obstacles import ObstacleSet
from robotd.planning.plan_runner import ProcessRunner, ThreadRunner
from robotd.planning.types import Command, Goal, Observation

from . import telemetry_builder as tb
from .commands import Decision, OperatorCommand
from .camera_worker import CameraWorker
from .config import DaemonConfig, load_sim_scenario
from .loop_timing import CycleSchedule, LoopStats
from .messages import CommandReply, ObstaclesMsg, PlanMsg, now_ns
from .motor_supervisor import MotorSupervisor
from .odometry import Odometry, PoseHistory
from .safety import Limits, StaleSensors, shape_command
from .sdnotify import Notifier, Watchdog
from .summary import RunSummary

log = logging.getLogger("robotd")

_STILL = 0.02  # |wheel speed| below this counts as standing [m/s]
_SEVERITY_LEVEL = {"info": logging.INFO, "warning": logging.WARNING, "error": logging.ERROR}


class StartupError(RuntimeError):
    """The daemon could not start (zenoh, motors, simulator); the message says what and why."""


class Daemon:
    """The robot's service. Build with a validated `DaemonConfig`, then ``await run()``.

    notifier: sd_notify sender (default: from $NOTIFY_SOCKET); record: MCAP file for every
    telemetry message; until_goal: stop with a verdict when the goal is reached, found
    unreachable, a collision is reported (sim) or `timeout` seconds pass after READY (default
    with sim: the scenario's time limit). `cycle_hook(daemon)` runs inside every cycle (tests:
    make the loop stall). `ready` is set once READY=1 went out.
    """

    def __init__(
        self,
        config: DaemonConfig,
        *,
        notifier: Notifier | None = None,
        record: str | Path | None = None,
        until_goal: bool = False,
        timeout: float | None = None,
        env: dict[str, str] | None = None,
    ) -> None:
        self.config = config
        self.notifier = notifier if notifier is not None else Notifier(env)
        self.watchdog = Watchdog.from_env(self.notifier, env)
        self.record_path = Path(record) if record is not None else None
        self.until_goal = until_goal
        self.timeout = timeout
        self.cycle_hook: Callable[[Daemon], None] | None = None
        self.ready = asyncio.Event()
        self.summary = RunSummary()
        self.stats = LoopStats(config.control.period, config.control.deadline_s)
        self.rig: Any = None
        self.motors: MotorSupervisor | None = None
        self.ultrasonic: UltrasonicDriver | None = None
        self.camera: CameraDriver | None = None
        self.camera_worker: CameraWorker | None = None
        self.session: Any = None
        self.publisher: Any = None
        self.command_server: Any = None
        self.recorder: Any = None
        robot = config.planning.robot
        runner = ProcessRunner() if config.control.planner_worker == "process" else ThreadRunner()
        self.controller = Controller(config.planning, runner)
        self.odometry = Odometry(config.motors.transmission.wheel_radius, robot.half_track, config.initial_pose_tuple,
                                 max_wheel_speed=robot.wheel_speed_max)
        self.pose_history = PoseHistory()
        self.stale = StaleSensors(config.safety, camera_enabled=config.camera.enabled)
        self.pipeline: PerceptionPipeline | None = None
        # what the robot is asked to do
        self.goal: Goal | None = None
        self.goal_reached = False
        self.unreachable_reason = ""
        self.stopped_reason = ""
        self.mode = "idle"
        self.reason = ""
        self.cycle = 0
        self.last_command = np.zeros(2)
        self.last_obstacles = ObstacleSet.empty()
        self.last_state: MotorsState | None = None
        self.counters: dict[str, int] = {"cycle_errors": 0}
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stop = asyncio.Event()
        self._stop_reason = ""
        self._outcome = ""
        self._outcome_reason = ""
        self._ready_at = 0.0
        self._goal_since = 0.0
        self._time_to_goal: float | None = None
        self._motor_generation = 0
        self._last_health_t = -math.inf
        self._last_health_states: tuple[Any, ...] = ()
        self._last_status = ("", "")
        self._last_status_t = -math.inf
        self._collision_logged = False
        self._error_logged = 0

    # ================================================================== public
    async def run(self) -> RunSummary:
        """Start, run the loop until stopped (or a verdict with until_goal), shut down."""
        self._loop = asyncio.get_running_loop()
        try:
            await self._start()
            await self._control_loop()
        finally:
            await self._shutdown()
        return self.summary

    def request_stop(self, reason: str) -> None:
        """Ask the daemon to stop (call on its loop, e.g. from a signal handler)."""
        if not self._stop_reason:
            self._stop_reason = reason
            log.info("stop requested: %s", reason)
        self._stop.set()

    def decide(self, command: OperatorCommand) -> Decision:
        """An operator command, validated by the command server; runs on the loop, never blocks."""
        if self.motors is None or not self.ready.is_set():
            return Decision.reject("robotd is starting up (HAL not configured yet); try again")
        if self._stop.is_set() and command.name != "estop":
            return Decision.reject("robotd is shutting down")
        if command.name == "goal" and command.goal is not None:
            if self.motors.estopped:
                return Decision.reject("e-stop latched: send cmd/resume first")
            if self.motors.latched:
                return Decision.reject(f"motor fault latched ({self.motors.fault or 'attempts exhausted'}): send cmd/resume first")
            self.set_goal(command.goal, source="cmd/goal")
            g = command.goal
            return Decision.accept(f"driving to ({g.x:g}, {g.y:g})")
        if command.name == "stop":
            self.stop_motion(command.note or "cmd/stop")
            return Decision.accept("stopping; goal dropped")
        if command.name == "estop":
            self.estop(command.note or "cmd/estop")
            return Decision.accept("e-stop latched until cmd/resume")
        if command.name == "resume":
            if self.motors.estopped or self.motors.latched:
                what = "e-stop" if self.motors.estopped else "motor fault latch"
                self.motors.resume()
                self._event("resumed", f"{what} released ({command.note or 'cmd/resume'}); idle until a goal")
                return Decision.accept(f"{what} released; idle until a goal")
            return Decision.accept("nothing to resume")
        return Decision.reject(f"unknown command {command.name!r}")

    def set_goal(self, goal: Goal, source: str = "config") -> None:
        """Drive to `goal` (map = odom frame), replacing any goal."""
        self.goal = goal
        self.goal_reached = False
        self.unreachable_reason = ""
        self.stopped_reason = ""
        self._goal_since = time.monotonic()
        self._event(
            "goal_accepted",
            f"goal ({goal.x:g}, {goal.y:g}) accepted from {source}",
            data={"x": goal.x, "y": goal.y, "yaw": goal.yaw, "tolerance": goal.tolerance, "source": source},
        )

    def stop_motion(self, reason: str) -> None:
        """Brake to a stop and drop the goal (cmd/stop)."""
        self.goal = None
        self.stopped_reason = reason
        self._event("stopped", f"stopped: {reason}; goal dropped", "warning", {"reason": reason})

    def estop(self, reason: str) -> None:
        """Emergency stop: Estop to the axes now, goal dropped, latched until resume."""
        assert self.motors is not None
        self.motors.estop()
        self.goal = None
        self.last_command = np.zeros(2)
        self._event("estop", f"e-stop: {reason}; latched until cmd/resume", "error", {"reason": reason})

    # ================================================================== start-up
    async def _start(self) -> None:
        cfg = self.config
        log.info("robotd starting: robot %s, config validated", cfg.robot_id)
        motors_cfg, us_cfg, cam_cfg = cfg.motors, cfg.ultrasonic, cfg.camera.driver_config() if cfg.camera.enabled else None
        if cfg.sim.enabled:
            motors_cfg, us_cfg, cam_cfg = await self._start_sim()
        await self._open_zenoh()
        self._event("started", f"robotd started (sim {'on: ' + cfg.sim.scenario if cfg.sim.enabled else 'off'})")

        self.motors = MotorSupervisor(
            lambda: create_motor_driver(motors_cfg),
            cfg.safety.motor_fault,
            motors_cfg.heartbeat_timeout,
            self._report,
            disarm_when_idle=cfg.control.disarm_when_idle,
        )
        try:
            await self.motors.configure()
        except MotorError as exc:
            raise StartupError(f"motors: {exc}") from exc
        self.ultrasonic = UltrasonicDriver(us_cfg)
        self.ultrasonic.start()
        self.pipeline = PerceptionPipeline(cfg.perception.pipeline_params(), us_cfg.sensors)
        if cam_cfg is not None:
            self.camera = CameraDriver(cam_cfg)
            self.camera.start()
            detector = CameraObstacleDetector(CameraModel(cfg.camera.model), cfg.perception.camera)
            self.camera_worker = CameraWorker(self.camera, detector, self.pose_history.at, max_age=cfg.safety.camera.max_age)
            self.camera_worker.start()
        await self._wait_for_sensors(cfg.control.sensor_startup_timeout)

        loop = self._loop
        assert loop is not None
        self._ready_at = loop.time()
        self.notifier.ready(f"HAL configured; robot {cfg.robot_id} idle")
        self.watchdog.start(self._ready_at)
        self.ready.set()
        self._event("ready", "HAL configured: motors, ultrasonic" + (", camera" if self.camera else "") + "; READY")
        if self.timeout is None and cfg.sim.enabled and self.until_goal:
            self.timeout = cfg.sim.time_limit or float(load_sim_scenario(cfg.sim).time_limit)
        if cfg.goal is not None:
            g = cfg.goal
            assert g.tolerance is not None
            self.set_goal(Goal(g.x, g.y, g.yaw, g.tolerance), source="config")

    async def _start_sim(self) -> tuple[MotorsConfig, UltrasonicConfig, Any]:
        from firmware_sim.rig import SimRig, SimRigConfig, parse_fault

        cfg = self.config
        rig_cfg = SimRigConfig(
            motors=cfg.motors,
            ultrasonic=cfg.ultrasonic,
            camera=cfg.camera.driver_config(),
            camera_model=cfg.camera.model,
            can_interface="virtual",
            can_channel=f"robotd-sim-{os.getpid()}-{id(self):x}",
            tick_period=cfg.sim.tick_period,
            camera_enabled=cfg.camera.enabled,
            camera_fps=cfg.sim.camera_fps,
            seed=cfg.sim.seed,
        )
        try:
            self.rig = SimRig(load_sim_scenario(cfg.sim), rig_cfg, faults=[parse_fault(f) for f in cfg.sim.faults])
            await asyncio.to_thread(self.rig.start)
        except Exception as exc:
            raise StartupError(f"sim: cannot start the simulated robot: {exc}") from exc
        drivers = self.rig.driver_configs()
        interface, channel = self.rig.can_bus
        log.info("sim: scenario %s; motors on %s:%s, ultrasonic on %s, camera %s", cfg.sim.scenario, interface, channel,
                 ", ".join(f"{n}={p}" for n, p in self.rig.ultrasonic_ports.items()),
                 drivers.camera.source if drivers.camera is not None else "off")
        return drivers.motors, drivers.ultrasonic, drivers.camera

    async def _open_zenoh(self) -> None:
        from .recorder import Recorder
        from .zenoh_link import CommandServer, TelemetryPublisher, ZenohLinkError, loop_handler, open_session

        cfg = self.config
        try:
            self.session = await asyncio.to_thread(open_session, cfg.zenoh)
        except ZenohLinkError as exc:
            raise StartupError(f"zenoh: {exc}") from exc
        sinks = []
        if self.record_path is not None:
            try:
                self.recorder = Recorder(self.record_path, cfg.robot_id)
            except OSError as exc:
                raise StartupError(f"--record {self.record_path}: {exc}") from exc
            sinks.append(self.recorder.record)
        self.publisher = await asyncio.to_thread(lambda: TelemetryPublisher(self.session, cfg.robot_id, sinks=sinks))
        assert self._loop is not None
        handler = loop_handler(self._loop, self.decide)
        self.command_server = await asyncio.to_thread(
            lambda: CommandServer(
                self.session,
                cfg.robot_id,
                cfg.goal_policy_model,
                handler,
                enabled=cfg.zenoh.commands_enabled,
                timeout=cfg.zenoh.command_timeout,
                on_reply=self._on_reply,
            )
        )
        where = cfg.zenoh.listen if cfg.zenoh.mode == "peer" else cfg.zenoh.routers
        log.info("zenoh %s session on %s; commands %s", cfg.zenoh.mode, where, "enabled" if cfg.zenoh.commands_enabled else "disabled")

    async def _wait_for_sensors(self, timeout: float) -> None:
        assert self._loop is not None and self.ultrasonic is not None
        deadline = self._loop.time() + timeout
        while self._loop.time() < deadline:
            us_ok = all(p.latest is not None for p in self.ultrasonic.ports.values())
            cam_ok = self.camera is None or self.camera.latest() is not None
            if us_ok and cam_ok:
                return
            await asyncio.sleep(0.05)
        missing = [n for n, p in self.ultrasonic.ports.items() if p.latest is None]
        if self.camera is not None and self.camera.latest() is None:
            missing.append("camera")
        log.warning("no data yet from %s after %.1f s; going on (the safety policies apply)", ", ".join(missing), timeout)

    # ================================================================== the loop
    async def _control_loop(self) -> None:
        loop = self._loop
        assert loop is not None
        ctl = self.config.control
        schedule = CycleSchedule(loop.time(), ctl.period, ctl.max_lateness)
        while not self._stop.is_set():
            delay = schedule.due - loop.time()
            if delay > 0:
                await asyncio.sleep(delay)
                if self._stop.is_set():
                    break
            slot = schedule.due
            started = loop.time()
            step_ms = self._cycle_safely(started)
            ended = loop.time()
            record = self.stats.record(slot, started, ended, step_ms)
            self.watchdog.cycle(ended, on_time=not record.deadline_missed)
            self.stats.skipped(schedule.advance(loop.time()))
            self._verdict(ended)
            # Yield twice: in the next loop iteration this task resumes before the I/O callbacks
            # (CAN, serial) that iteration's poll found; the second yield lets them run first, so
            # a late cycle still reads the frames that arrived during the previous one.
            await asyncio.sleep(0)
            await asyncio.sleep(0)

    def _cycle_safely(self, now: float) -> float:
        try:
            return self._cycle(now)
        except Exception:  # never die of a bad cycle: stop the wheels, count, go on
            self.counters["cycle_errors"] += 1
            if self._error_logged < 10:
                self._error_logged += 1
                log.exception("control cycle %d failed; wheels stopped", self.cycle)
            self.last_command = np.zeros(2)
            if self.motors is not None:
                with contextlib.suppress(Exception):
                    self.motors.send(0.0, 0.0)
            return 0.0

    def _cycle(self, now: float) -> float:
        assert self.motors is not None and self.ultrasonic is not None and self.pipeline is not None
        cfg = self.config
        self.cycle += 1
        if self.cycle_hook is not None:
            self.cycle_hook(self)
        stamp = now_ns()

        # ---- read
        ms = self.motors.state()
        self.last_state = ms
        if self.motors.generation != self._motor_generation:  # a fresh driver: positions restart
            self._motor_generation = self.motors.generation
            self.odometry.rebase()
        max_age = cfg.safety.encoders.max_age  # an old estimate is no measurement: skipped, NaN
        fresh = [w.encoder_age <= max_age for w in (ms.left, ms.right)]
        positions = [w.position if ok else None for w, ok in zip((ms.left, ms.right), fresh)]
        self.odometry.update(positions[0], positions[1], now)
        pose = self.odometry.pose
        self.pose_history.add(now, pose)
        wheel_speeds = np.array([_or_nan(w.velocity) if ok else math.nan for w, ok in zip((ms.left, ms.right), fresh)])
        v, w = (float(x) for x in wheels_to_twist(wheel_speeds, cfg.planning.robot.half_track))
        self.ultrasonic.motion(now, v, w)  # the plausibility checks need the robot's motion
        ranges = self.ultrasonic.ranges(now)
        detection = self.camera_worker.take() if self.camera_worker is not None else None
        obstacles = self.pipeline.update_with_detection(now, pose, ranges, detection)
        self.ultrasonic.cross_check(self.pipeline.doubts)
        self.last_obstacles = obstacles

        # ---- safety
        limits = Limits()
        us_ages = {name: port.health.age(now) for name, port in self.ultrasonic.ports.items()}
        cam_age = self.camera.health.age(now) if self.camera is not None else None
        encoder_age = max(ms.left.encoder_age, ms.right.encoder_age)
        degraded = self.ultrasonic.degraded(now)
        cam_doubt = self.camera.health.degraded_reason(now) if self.camera is not None else None
        if cam_doubt is not None:
            degraded["camera"] = cam_doubt
        self._degraded_events(degraded)
        for change in self.stale.evaluate(us_ages, cam_age, encoder_age, limits, degraded=degraded):
            self._stale_event(change)
        driving = self.goal is not None and not self.goal_reached and not self.unreachable_reason
        want_armed = not self.motors.estopped and (driving or cfg.control.activate == "at_start")
        still = bool(np.all(np.nan_to_num(np.abs(wheel_speeds)) < _STILL) and np.all(np.abs(self.last_command) < 1e-3))
        self.motors.update(now, ms, want_armed=want_armed, wheels_still=still)
        if self.motors.estopped:
            limits.stop("e-stop latched")
        elif self.motors.fault or self.motors.latched:
            limits.stop(f"motor fault: {self.motors.fault or 'latched'}")

        # ---- decide
        goal = None if self.motors.estopped else self.goal
        cmd = self.controller.step(Observation(now, pose, wheel_speeds, obstacles, goal))
        self._follow(cmd)
        max_delta = cfg.planning.robot.wheel_accel_max * cfg.control.period
        u = shape_command(cmd.wheel_speeds, self.last_command, limits, max_delta)
        if not self.motors.ready:
            u = np.zeros(2)  # still written while the driver is active: it feeds the axes' watchdog
        self.motors.send(float(u[0]), float(u[1]))
        self.last_command = u

        # ---- report
        self.mode, self.reason = self._mode(cmd, limits)
        self._publish(stamp, now, ms, pose, (v, w), wheel_speeds, u, cmd)
        self._status(now, pose, v)
        return cmd.diagnostics.step_ms

    def _follow(self, cmd: Command) -> None:
        """Events from what the controller says about the goal."""
        if self.goal is None:
            return
        if cmd.status == "goal_reached" and not self.goal_reached:
            self.goal_reached = True
            self._time_to_goal = time.monotonic() - self._goal_since
            g = self.goal
            self._event("goal_reached", f"goal ({g.x:g}, {g.y:g}) reached in {self._time_to_goal:.1f} s",
                        data={"x": g.x, "y": g.y, "time_s": round(self._time_to_goal, 3)})
        elif cmd.status == "unreachable" and not self.unreachable_reason:
            self.unreachable_reason = cmd.diagnostics.reason or "no collision-free path"
            g = self.goal
            self._event("goal_unreachable", f"goal ({g.x:g}, {g.y:g}) unreachable: {self.unreachable_reason}", "warning",
                        {"x": g.x, "y": g.y, "reason": self.unreachable_reason})

    def _mode(self, cmd: Command, limits: Limits) -> tuple[str, str]:
        assert self.motors is not None
        if self.motors.estopped:
            return "estop", "e-stop latched: send cmd/resume"
        if self.motors.fault or self.motors.latched:
            return "fault", f"motors: {self.motors.fault or 'fault latched: send cmd/resume'}"
        if self.goal is None:
            return ("stopped", self.stopped_reason) if self.stopped_reason else ("idle", "")
        if self.unreachable_reason:
            return "unreachable", self.unreachable_reason
        if self.goal_reached:
            return "goal_reached", ""
        if limits.hold:
            return "braking", limits.reason
        if not self.motors.ready:
            return "navigating", "arming the motors"
        reason = "; ".join(r for r in (cmd.diagnostics.reason, limits.reason) if r)
        status = cmd.status if cmd.status in ("navigating", "braking") else "navigating"
        return status, reason

    # ================================================================== verdicts
    def _verdict(self, now: float) -> None:
        if self.rig is not None and self.cycle % 5 == 0:
            truth = self.rig.truth()
            if truth.collided and not self._collision_logged:
                self._collision_logged = True
                log.error("sim: collision at t=%.2f s (min clearance %.3f m)", truth.collision_time or truth.time, truth.min_clearance)
                if self.until_goal:
                    self._finish("collision", f"footprint contact at t={truth.collision_time or truth.time:.2f} s")
        if not self.until_goal or self._outcome:
            return
        if self.goal_reached:
            self._finish("reached", "")
        elif self.unreachable_reason:
            self._finish("unreachable", self.unreachable_reason)
        elif self.timeout is not None and now - self._ready_at > self.timeout:
            self._finish("timeout", f"no verdict within {self.timeout:g} s")

    def _finish(self, outcome: str, reason: str) -> None:
        if not self._outcome:
            self._outcome, self._outcome_reason = outcome, reason
            self.request_stop(f"--until-goal: {outcome}")

    # ================================================================== telemetry and events
    def _publish(self, stamp: int, now: float, ms: MotorsState, pose: np.ndarray, twist: tuple[float, float],
                 wheel_speeds: np.ndarray, u: np.ndarray, cmd: Command) -> None:
        pub, cfg, rid = self.publisher, self.config, self.config.robot_id
        if pub is None:
            return
        tcfg = cfg.telemetry
        pub.publish("state", tb.state_msg(
            rid, stamp, pose=pose, twist=twist, wheel_speeds=wheel_speeds, wheel_command=u, mode=self.mode,
            reason=self.reason, goal=self.goal, step_ms=cmd.diagnostics.step_ms, cycle=self.cycle))
        if self.cycle % tcfg.obstacles_every == 0:
            pub.publish("obstacles", ObstaclesMsg.from_obstacle_set(rid, stamp, self.last_obstacles))
        if self.cycle % tcfg.plan_every == 0 or cmd.diagnostics.replanned:
            pub.publish("plan", PlanMsg.from_diagnostics(rid, stamp, cmd.diagnostics))
        if self.cycle % tcfg.ultrasonic_every == 0 and self.ultrasonic is not None:
            pub.publish("sensors/ultrasonic", tb.ultrasonic_msg(rid, stamp, self.ultrasonic, now))
        states = self._component_states(now, ms)
        if states != self._last_health_states or now - self._last_health_t >= tcfg.health_period:
            self._last_health_states, self._last_health_t = states, now
            pub.publish("health", tb.health_msg(rid, stamp, self._components(now, ms), self.stats, pub.stats()))

    def _component_states(self, now: float, ms: MotorsState) -> tuple[Any, ...]:
        """What decides whether health changed (cheap: no counters, no percentiles)."""
        assert self.motors is not None and self.ultrasonic is not None
        parts: list[Any] = [ms.health.get("state"), bool(self.motors.fault), bool(self.unreachable_reason),
                            "encoders" in self.stale.stale]
        parts.extend(port.health.state(now) for port in self.ultrasonic.ports.values())
        if self.camera is not None:
            parts.append(self.camera.health.state(now))
        return tuple(parts)

    def _components(self, now: float, ms: MotorsState) -> list[dict[str, Any]]:
        assert self.motors is not None and self.ultrasonic is not None and self.pipeline is not None
        comps: list[dict[str, Any]] = []
        motors = dict(ms.health)
        counters = dict(motors.get("counters") or {})
        counters.update({f"supervisor.{k}": v for k, v in self.motors.counters.items()})
        motors["counters"] = counters
        if self.motors.fault and motors.get("state") != "fault":
            motors["state"], motors["fault"] = "fault", self.motors.fault
        comps.append(motors)
        comps.extend(self.ultrasonic.health_snapshot(now))
        if self.camera is not None:
            comps.append(self.camera.health.snapshot(now))
        perception = dict(self.pipeline.stats)
        perception.update({f"tracker.{k}": v for k, v in self.pipeline.tracker.stats.items()})
        if self.camera_worker is not None:
            perception.update(self.camera_worker.counters_snapshot())
        comps.append(tb.component("perception", counters=perception))
        comps.append(tb.component(
            "planner",
            "fault" if self.unreachable_reason else "ok",
            fault=self.unreachable_reason or None,
            counters={"plan_failures": self.controller.failures},
        ))
        odo_state = "stale" if "encoders" in self.stale.stale else "ok"
        comps.append(tb.component("odometry", odo_state, counters=dict(self.odometry.counters)))
        loop_counters = self.stats.counters()
        loop_counters["cycle_errors"] = self.counters["cycle_errors"]
        loop_counters["watchdog_pings"] = self.watchdog.pings
        loop_counters["watchdog_withheld"] = self.watchdog.withheld
        comps.append(tb.component("control_loop", counters=loop_counters))
        if self.command_server is not None:
            comps.append(tb.component("commands", counters=self.command_server.stats()))
        return comps

    def _event(self, kind: str, message: str, severity: str = "info", data: dict[str, Any] | None = None) -> None:
        log.log(_SEVERITY_LEVEL.get(severity, logging.INFO), "event %s: %s", kind, message)
        if self.publisher is not None:
            self.publisher.publish("events", tb.event_msg(self.config.robot_id, now_ns(), kind, message, severity, data))

    def _report(self, kind: str, message: str, severity: str, data: dict[str, Any]) -> None:
        self._event(kind, message, severity, data)

    def _degraded_events(self, degraded: dict[str, str]) -> None:
        """sensor_degraded when a sensor's data becomes doubted, sensor_recovered when it is trusted again."""
        before: dict[str, str] = getattr(self, "_degraded", {})
        for name in degraded.keys() - before.keys():
            self._event("sensor_degraded", f"{name} degraded: {degraded[name]}", "warning",
                        {"component": name, "reason": degraded[name]})
        for name in before.keys() - degraded.keys():
            self._event("sensor_recovered", f"{name} trusted again", "info", {"component": name})
        self._degraded = dict(degraded)

    def _stale_event(self, change: Any) -> None:
        if change.stale:
            heard = "never heard" if math.isinf(change.age) else f"{change.age:.2f} s old"
            what = "stopping" if change.action == "stop" else "slowing down"
            self._event("sensor_stale", f"{change.component} stale ({heard}): {what}", "warning",
                        {"component": change.component, "action": change.action})
        else:
            self._event("sensor_recovered", f"{change.component} fresh again", "info", {"component": change.component})

    def _on_reply(self, reply: CommandReply) -> None:
        """Command server thread: a rejected command becomes an event (the publisher is thread-safe)."""
        if reply.status == "rejected" and self.publisher is not None:
            self.publisher.publish("events", tb.event_msg(
                self.config.robot_id, now_ns(), "command_rejected", f"cmd/{reply.command} rejected: {reply.reason}",
                "warning", {"command": reply.command, "reason": reply.reason}))

    def _status(self, now: float, pose: np.ndarray, v: float) -> None:
        key = (self.mode, self.reason)
        if key == self._last_status and now - self._last_status_t < self.config.telemetry.status_period:
            return
        self._last_status, self._last_status_t = key, now
        text = self.mode
        if self.goal is not None and self.mode in ("navigating", "braking"):
            d = math.hypot(self.goal.x - pose[0], self.goal.y - pose[1])
            text = f"{self.mode} to ({self.goal.x:g}, {self.goal.y:g}): {d:.1f} m to go at {v:.2f} m/s"
        elif self.mode == "idle":
            text = "idle: waiting for a goal"
        if self.reason:
            text += f" ({self.reason})"
        self.notifier.status(text[:200])

    # ================================================================== shutdown
    async def _shutdown(self) -> None:
        loop = self._loop
        assert loop is not None
        t0 = loop.time()
        reason = self._stop_reason or "start-up failed"
        self.notifier.stopping(f"stopping: {reason}")
        if self.motors is not None:
            await self.motors.shutdown(self.config.control.shutdown_timeout)
            ms = self.motors.state()
            log.info("motors stopped: left %s, right %s (last heartbeats)", ms.left.axis_state, ms.right.axis_state)
        if self.ultrasonic is not None:
            await self.ultrasonic.shutdown()
        self.controller.runner.close()
        if self.rig is not None:
            with contextlib.suppress(Exception):
                axes = self.rig.odrive.snapshot()["axes"]
                log.info("sim: twin axes after stop: %s", ", ".join(f"node {n} {a['state']}" for n, a in axes.items()))
        stop_s = loop.time() - t0
        self._build_summary(loop.time())
        self._event("shutdown", f"robotd stopped ({reason}); wheels stopped and axes idle in {stop_s:.2f} s",
                    data={"outcome": self.summary.outcome, "stop_s": round(stop_s, 3)})
        log.info("wheels stopped in %.3f s after the stop request", stop_s)
        await asyncio.gather(*(asyncio.to_thread(f) for f in self._closers()), return_exceptions=True)
        if self.recorder is not None:
            with contextlib.suppress(Exception):
                self.recorder.close()
        if self.rig is not None:
            with contextlib.suppress(Exception):
                await asyncio.to_thread(self.rig.stop)
        self.notifier.close()

    def _closers(self) -> list[Callable[[], None]]:
        """Blocking close calls, run off the loop in parallel, in dependency order within each."""
        out: list[Callable[[], None]] = []
        camera, worker = self.camera, self.camera_worker
        if camera is not None:

            def close_camera() -> None:
                if worker is not None:
                    worker.stop(timeout=0.5)
                camera.stop(timeout=0.5)

            out.append(close_camera)
        pub, server, session = self.publisher, self.command_server, self.session

        def close_zenoh() -> None:
            if server is not None:
                server.close(timeout=0.5)
            if pub is not None:
                pub.close(timeout=0.5)
            if session is not None:
                session.close()

        out.append(close_zenoh)
        return out

    def _build_summary(self, now: float) -> None:
        s = self.summary
        st = self.stats
        if self._outcome:
            s.outcome, s.reason = self._outcome, self._outcome_reason
        else:
            s.outcome = "interrupted" if self.until_goal else "stopped"
            s.reason = self._stop_reason
        s.run_time_s = max(0.0, now - self._ready_at) if self._ready_at else 0.0
        s.time_to_goal_s = self._time_to_goal
        s.cycles = st.cycles
        s.step_ms_p50, s.step_ms_p99, s.step_ms_max = st.step_ms(50), st.step_ms(99), st.max_step_ms if st.cycles else None
        s.cycle_ms_p50, s.cycle_ms_p99, s.cycle_ms_max = st.cycle_ms(50), st.cycle_ms(99), st.max_cycle_ms if st.cycles else None
        s.overruns, s.deadline_misses, s.skipped_slots = st.overruns, st.deadline_misses, st.skipped_slots
        s.path_length_m, s.path_length_source = self.odometry.distance, "odometry"
        pose = self.odometry.pose
        if self.goal is not None:
            s.final_goal_distance_m = math.hypot(self.goal.x - pose[0], self.goal.y - pose[1])
        if self.rig is not None:
            with contextlib.suppress(Exception):
                truth = self.rig.truth()
                s.path_length_m, s.path_length_source = truth.distance_travelled, "simulator truth"
                s.min_clearance_m = truth.min_clearance if math.isfinite(truth.min_clearance) else None
                s.collided = truth.collided
                if self.goal is not None:
                    s.final_goal_distance_m = math.hypot(self.goal.x - truth.pose[0], self.goal.y - truth.pose[1])
                    s.final_goal_distance_source = "simulator truth"
        if self.publisher is not None:
            with contextlib.suppress(Exception):
                s.telemetry = self.publisher.stats()


def _or_nan(value: float | None) -> float:
    return math.nan if value is None else float(value)
