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

E-stop (robotd.service.safety_state): an e-stop from cmd/estop, from the axes' ESTOP_REQUESTED
(an Estop frame from another bus node) or found persisted at start-up is latched in the state
directory before it is reported; only cmd/resume releases it. The command server engages the
latch from its own thread, so an e-stop holds even when the loop is late; the next cycle sends
Estop to the axes. A run marker in the state directory tells a restart after an unclean exit:
robotd then comes up disarmed (``safety.after_unclean_exit``) and says why.

Failed cycles: a cycle that raises is a missed deadline (no WATCHDOG=1); after
``control.max_failed_cycles`` consecutive failures robotd stops the wheels, reports
``cycle_failures`` and exits with `EXIT_CYCLE_FAILURES` so that systemd restarts it.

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
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hal.camera.config import CameraConfig
from hal.camera.driver import CameraDriver
from hal.motors.base import MotorError, MotorsState, create_motor_driver
from hal.motors.config import MotorsConfig
from hal.ultrasonic.config import UltrasonicConfig
from hal.ultrasonic.driver import UltrasonicDriver
from robotd.perception.camera_model import CameraModel
from robotd.perception.camera_obstacles import CameraObstacleDetector
from robotd.perception.pipeline import PerceptionPipeline
from robotd.planning.controller import Controller
from robotd.planning.goal_checker import GoalChecker
from robotd.planning.kinematics import wheels_to_twist
from robotd.planning.obstacles import ObstacleSet
from robotd.planning.plan_runner import ProcessRunner, ThreadRunner
from robotd.planning.types import Command, Goal, Observation

from .camera_worker import CameraWorker
from .commands import Decision, OperatorCommand
from .config import DaemonConfig, load_sim_scenario
from .jog import Jog
from .loop_gc import LoopGc
from .loop_timing import CycleSchedule, LoopStats
from .messages import now_ns
from .modes import Mode, Outcome, Severity
from .motor_supervisor import MotorSupervisor
from .odometry import Odometry, PoseHistory
from .reporter import CycleReport, HealthSources, Reporter
from .safety import Limits, StaleSensors, shape_command
from .safety_state import EstopSource, SafetyState, resolve_state_dir
from .sdnotify import Notifier, Watchdog
from .sim_host import SimHost, SimHostError
from .summary import RunSummary

log = logging.getLogger("robotd")

_STILL = 0.02  # |wheel speed| below this counts as standing [m/s]


#: exit status of robotd when control cycles kept failing (systemd restarts it: Restart=on-failure)
EXIT_CYCLE_FAILURES = 7
#: deadline misses in a row that make a ``loop_late`` event
LATE_STREAK = 3


@dataclass(frozen=True)
class Reading:
    """One cycle's inputs: stamp [ns since the epoch], the motors' state, pose (x, y, yaw) in odom,
    measured rim speeds [m/s] (NaN: stale encoder), twist (v [m/s], omega [rad/s]), obstacles (odom)."""

    stamp: int
    motors_state: MotorsState
    pose: np.ndarray
    wheel_speeds: np.ndarray
    twist: tuple[float, float]
    obstacles: ObstacleSet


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
        self.loop_gc = LoopGc(min_slack=0.25 * config.control.period)
        self.sim: SimHost | None = None
        self.motors: MotorSupervisor | None = None
        self.ultrasonic: UltrasonicDriver | None = None
        self.camera: CameraDriver | None = None
        self.camera_worker: CameraWorker | None = None
        self.session: Any = None
        self.publisher: Any = None
        self.command_server: Any = None
        self.recorder: Any = None
        self.exporters: list[Any] = []  # [foxglove] / [ros2] telemetry exporters: .sink, .close()
        robot = config.planning.robot
        runner = ProcessRunner() if config.control.planner_worker == "process" else ThreadRunner()
        self.controller = Controller(config.planning, runner)
        self.jog = Jog()  # cmd/jog (jog.py)
        self.odometry = Odometry(config.motors.transmission.wheel_radius, robot.half_track, config.initial_pose_tuple,
                                 max_wheel_speed=robot.wheel_speed_max)
        self.pose_history = PoseHistory()
        self.reporter = Reporter(config, self.notifier)
        self.goal_checker = GoalChecker(config.planning.yaw_tolerance)
        self.stale = StaleSensors(config.safety, camera_enabled=config.camera.enabled)
        self.safety_state = SafetyState(resolve_state_dir(config.safety.state_dir))
        self.restart_hold = ""  # why robotd came up disarmed after an unclean exit ("" : it did not)
        self.exit_code = 0  # non-zero: the daemon gave up (EXIT_CYCLE_FAILURES)
        self.failed_cycles = 0  # consecutive
        self._last_cycle_error = ""
        self._late_streak = 0
        self._stop_pending = ""  # a cmd/stop taken by the command server thread, applied by the loop
        self.pipeline: PerceptionPipeline | None = None
        # what the robot is asked to do
        self.goal: Goal | None = None
        self.goal_reached = False
        self.unreachable_reason = ""
        self.stopped_reason = ""
        self.mode = Mode.IDLE
        self.reason = ""
        self.cycle = 0
        self.adopted_plan = False  # the last cycle's step adopted a new global plan
        self.last_command = np.zeros(2)
        self.last_obstacles = ObstacleSet.empty()
        self.last_state: MotorsState | None = None
        self.counters: dict[str, int] = {"cycle_errors": 0}
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stop = asyncio.Event()
        self._stop_reason = ""
        self._outcome: Outcome | None = None
        self._outcome_reason = ""
        self._ready_at = 0.0
        self._goal_since = 0.0
        self._time_to_goal: float | None = None
        self._motor_generation = (0, 0, 0)  # (driver generation, left, right position epoch)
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
        note = f"; note: {command.malformed}" if command.malformed else ""
        if command.name == "estop":
            self.jog.cancel()
            self.estop(command.note or "cmd/estop", malformed=command.malformed)
            if self.motors is None or not self.ready.is_set():
                return Decision.accept(f"e-stop latched (persisted) until cmd/resume; applied when the motors are up{note}")
            return Decision.accept(f"e-stop latched until cmd/resume{note}")
        if command.name == "stop":
            self.jog.cancel()
            self.stop_motion(command.note or "cmd/stop", malformed=command.malformed)
            return Decision.accept(f"stopping; goal dropped{note}")
        if self.motors is None or not self.ready.is_set():
            return Decision.reject("robotd is starting up (HAL not configured yet); try again")
        if self._stop.is_set():
            return Decision.reject("robotd is shutting down")
        if command.name == "goal" and command.goal is not None:
            if self.motors.estopped or self.safety_state.latched:
                return Decision.reject("e-stop latched: send cmd/resume first")
            if self.motors.latched:
                return Decision.reject(f"motor fault latched ({self.motors.fault or 'attempts exhausted'}): send cmd/resume first")
            self._end_restart_hold("cmd/goal")
            self.set_goal(command.goal, source="cmd/goal")
            g = command.goal
            return Decision.accept(f"driving to ({g.x:g}, {g.y:g})")
        if command.name == "jog" and command.jog is not None:
            return self.jog.decide(self, command.jog, asyncio.get_running_loop().time())
        if command.name == "resume":
            if self.motors.estopped or self.motors.latched or self.safety_state.latched:
                what = "e-stop" if self.motors.estopped or self.safety_state.latched else "motor fault latch"
                self.safety_state.release()
                self.motors.resume()
                self._end_restart_hold("cmd/resume")
                self._event("resumed", f"{what} released ({command.note or 'cmd/resume'}); idle until a goal")
                return Decision.accept(f"{what} released; idle until a goal")
            if self.restart_hold:
                self._end_restart_hold("cmd/resume")
                return Decision.accept("restart hold released; idle until a goal")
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

    def stop_motion(self, reason: str, malformed: str = "") -> None:
        """Brake to a stop and drop the goal (cmd/stop); malformed: what was wrong with its body."""
        self.goal = None
        self.stopped_reason = reason
        self._stop_pending = ""
        text = f"stopped: {reason}; goal dropped" + (f" (cmd/stop {malformed})" if malformed else "")
        self._event("stopped", text, Severity.WARNING, {"reason": reason, "malformed": malformed or None})

    def estop(self, reason: str, malformed: str = "", source: EstopSource = EstopSource.OPERATOR) -> None:
        """Emergency stop: latched and persisted, Estop to the axes now, goal dropped, until resume.

        Safe before the motors exist (start-up): the latch is applied when they are configured."""
        self.safety_state.engage(reason, source)
        self._apply_latch()
        text = f"e-stop ({source}): {reason}; latched until cmd/resume" + (f" (cmd/estop {malformed})" if malformed else "")
        self._event("estop", text, Severity.ERROR, {"reason": reason, "source": str(source), "malformed": malformed or None,
                                             "persisted": self.safety_state.write_errors == 0})

    def on_safety_command(self, command: OperatorCommand) -> None:
        """Command server thread, before the loop decides: latch an e-stop / note a stop at once."""
        if command.name == "estop":
            self.safety_state.engage(command.note or "cmd/estop", EstopSource.OPERATOR)
        elif command.name == "stop":
            self._stop_pending = command.note or "cmd/stop"

    def _apply_latch(self) -> None:
        """Make the motors and the goal follow the persisted latch (idempotent)."""
        self.goal = None
        self.last_command = np.zeros(2)
        if self.motors is not None and not self.motors.estopped:
            self.motors.estop()

    def _end_restart_hold(self, by: str) -> None:
        if self.restart_hold:
            log.info("restart hold released by %s", by)
            self.restart_hold = ""

    # ================================================================== start-up
    async def _start(self) -> None:
        cfg = self.config
        log.info("robotd starting: robot %s, config validated", cfg.robot_id)
        self._open_safety_state()
        motors_cfg, us_cfg, cam_cfg = cfg.motors, cfg.ultrasonic, cfg.camera.driver_config() if cfg.camera.enabled else None
        if cfg.sim.enabled:
            motors_cfg, us_cfg, cam_cfg = await self._start_sim()
        await self._open_zenoh()
        self._event("started", f"robotd started (sim {'on: ' + cfg.sim.scenario if cfg.sim.enabled else 'off'})")
        self._report_restart_state()
        _, security = cfg.zenoh.command_security(cfg.sim.enabled)
        if security.startswith("open"):
            self._event("insecure", f"zenoh commands without login or access control ({security}): any local process"
                        " can drive or e-stop this simulated robot; a real robot needs [zenoh.auth] and [zenoh.acl]",
                        "warning", {"security": security})

        self.motors = MotorSupervisor(
            lambda: create_motor_driver(motors_cfg),
            cfg.safety.motor_fault,
            motors_cfg.heartbeat_timeout,
            self.reporter.report,
            disarm_when_idle=cfg.control.disarm_when_idle,
        )
        try:
            await self.motors.configure()
        except MotorError as exc:
            raise StartupError(f"motors: {exc}") from exc
        if self.safety_state.latched:
            self._apply_latch()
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
        if cfg.goal is not None and not self.safety_state.latched and not self.restart_hold:
            g = cfg.goal
            assert g.tolerance is not None
            self.set_goal(Goal(g.x, g.y, g.yaw, g.tolerance), source="config")

    def _open_safety_state(self) -> None:
        """Read the latch and the run marker the previous run left; write ours."""
        st = self.safety_state
        try:
            st.open()
        except OSError as exc:
            raise StartupError(f"safety.state_dir {st.directory}: cannot use it for the e-stop latch: {exc}") from exc
        st.mark_running()
        if st.write_errors:
            raise StartupError(f"safety.state_dir {st.directory}: cannot write the run marker: {st.last_write_error}")
        if st.previous_unclean and self.config.safety.after_unclean_exit == "disarmed":
            self.restart_hold = "the previous run did not stop cleanly"
            started = st.previous_run.get("started_ns")
            if isinstance(started, int):
                self.restart_hold += f" (pid {st.previous_run.get('pid')}, started {(time.time_ns() - started) / 1e9:.0f} s ago)"
        log.info("safety state in %s: e-stop %s; previous run %s", st.directory,
                 "LATCHED" if st.latched else "released", "unclean" if st.previous_unclean else "clean or none")

    def _report_restart_state(self) -> None:
        st = self.safety_state
        if st.latch is not None:
            latch = st.latch
            self._event("estop", f"e-stop latched before this start ({latch.source}: {latch.reason}); holding until"
                        " cmd/resume", Severity.ERROR, {"reason": latch.reason, "source": str(EstopSource.PERSISTED),
                                                 "latched_source": str(latch.source), "stamp_ns": latch.stamp_ns})
        if self.restart_hold:
            self._event("restart_hold", f"restarted after an unclean exit: {self.restart_hold}; disarmed, the"
                        " configured goal is not driven until cmd/goal or cmd/resume", Severity.WARNING,
                        {"reason": self.restart_hold})

    async def _start_sim(self) -> tuple[MotorsConfig, UltrasonicConfig, CameraConfig | None]:
        try:
            self.sim = SimHost(self.config, can_channel=f"robotd-sim-{os.getpid()}-{id(self):x}")
            drivers = await asyncio.to_thread(self.sim.start)
        except SimHostError as exc:
            raise StartupError(f"sim: {exc}") from exc
        log.info("sim: %s", drivers.description)
        return drivers.motors, drivers.ultrasonic, drivers.camera

    async def _open_zenoh(self) -> None:
        from robotd.telemetry.exporters import open_exporters

        from .recorder import open_recorder
        from .zenoh_link import CommandServer, TelemetryPublisher, ZenohLinkError, loop_handler, open_session

        cfg = self.config
        try:
            self.session = await asyncio.to_thread(open_session, cfg.zenoh)
        except ZenohLinkError as exc:
            raise StartupError(f"zenoh: {exc}") from exc
        sinks = []
        try:  # --record FILE, else [recording] (recorder.open_recorder)
            self.recorder = open_recorder(self.record_path, cfg)
        except OSError as exc:
            raise StartupError(f"recording {self.record_path or cfg.recording.dir}: {exc}") from exc
        if self.recorder is not None:
            sinks.append(self.recorder.record)
        try:
            self.exporters = await asyncio.to_thread(open_exporters, cfg, self.recorder, lambda: self.camera,
                                                     self.session)
        except Exception as exc:
            raise StartupError(f"telemetry export: {exc}") from exc
        sinks += [e.sink for e in self.exporters]
        self.publisher = await asyncio.to_thread(lambda: TelemetryPublisher(self.session, cfg.robot_id, sinks=sinks))
        self.reporter.publisher = self.publisher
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
                on_reply=self.reporter.on_reply,
                on_safety=self.on_safety_command,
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
        self.loop_gc.start()  # the collector only in the slack after a cycle (loop_gc.py)
        try:
            await self._run_cycles(loop, schedule)
        finally:
            self.loop_gc.close()
            g = self.loop_gc
            log.info("gc between cycles: %d collections (%.1f ms max, %.0f ms in all), %d skipped for lack of slack",
                     g.collections, g.max_collect_s * 1e3, g.collect_s * 1e3, g.skipped)

    async def _run_cycles(self, loop: asyncio.AbstractEventLoop, schedule: CycleSchedule) -> None:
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
            record = self.stats.record(slot, started, ended, step_ms or 0.0, adopted=self.adopted_plan)
            self.watchdog.cycle(ended, on_time=step_ms is not None and not record.deadline_missed)
            if step_ms is None:
                self._cycle_failed()
            self._track_lateness(record.deadline_missed)
            self.stats.skipped(schedule.advance(loop.time()))
            self._verdict(ended)
            self.loop_gc.after_cycle(schedule.due - loop.time())
            # Yield twice: in the next loop iteration this task resumes before the I/O callbacks
            # (CAN, serial) that iteration's poll found; the second yield lets them run first, so
            # a late cycle still reads the frames that arrived during the previous one.
            await asyncio.sleep(0)
            await asyncio.sleep(0)

    def _track_lateness(self, missed: bool) -> None:
        """Event ``loop_late`` once per streak of LATE_STREAK deadline misses in a row."""
        self._late_streak = self._late_streak + 1 if missed else 0
        if self._late_streak == LATE_STREAK:
            self._event("loop_late", f"{LATE_STREAK} control cycles in a row missed their deadline"
                        f" ({self.config.control.deadline_s * 1e3:.0f} ms): no WATCHDOG=1 while this lasts", Severity.WARNING,
                        {"deadline_misses": self.stats.deadline_misses})

    def _cycle_failed(self) -> None:
        """One more failed cycle in a row; at control.max_failed_cycles stop and exit non-zero."""
        if self.failed_cycles == 1:
            self._event("cycle_error", f"control cycle {self.cycle} failed ({self._last_cycle_error}); wheels"
                        f" commanded to zero, no WATCHDOG=1", Severity.ERROR, {"cycle": self.cycle, "error": self._last_cycle_error})
        limit = self.config.control.max_failed_cycles
        if self.failed_cycles < limit or self.exit_code:
            return
        self.exit_code = EXIT_CYCLE_FAILURES
        self._event("cycle_failures", f"{self.failed_cycles} control cycles in a row failed; wheels stopped, exiting"
                    f" with status {EXIT_CYCLE_FAILURES} for a restart", Severity.ERROR,
                    {"failed_cycles": self.failed_cycles, "exit_code": EXIT_CYCLE_FAILURES})
        self.request_stop(f"{self.failed_cycles} consecutive failed control cycles")

    def _cycle_safely(self, now: float) -> float | None:
        """The cycle's planner step time [ms], or None when it failed (wheels commanded to zero)."""
        try:
            step_ms = self._cycle(now)
        except Exception as exc:  # never die of a bad cycle: stop the wheels, count, go on
            self._last_cycle_error = f"{type(exc).__name__}: {exc}"[:200]
            self.failed_cycles += 1
            self.counters["cycle_errors"] += 1
            if self._error_logged < 10:
                self._error_logged += 1
                log.exception("control cycle %d failed; wheels stopped", self.cycle)
            self.last_command = np.zeros(2)
            if self.motors is not None:
                with contextlib.suppress(Exception):
                    self.motors.send(0.0, 0.0)
            return None
        self.failed_cycles = 0
        return step_ms

    def _cycle(self, now: float) -> float:
        """read -> update -> write, then report; the controller's step time [ms]."""
        self.cycle += 1
        self.adopted_plan = False
        if self.cycle_hook is not None:
            self.cycle_hook(self)
        reading = self._read(now)
        cmd, limits, u = self._update(now, reading)
        self._write(u)
        self.mode, self.reason = self._mode(cmd, limits)
        self._report_cycle(now, reading, cmd, u)
        self.adopted_plan = cmd.diagnostics.adopted_plan
        return cmd.diagnostics.step_ms

    def _read(self, now: float) -> Reading:
        """The newest motor state, odometry, ultrasonic ranges and camera detection -> obstacles."""
        assert self.motors is not None and self.ultrasonic is not None and self.pipeline is not None
        cfg = self.config
        stamp = now_ns()
        ms = self.motors.state()
        self.last_state = ms
        # a fresh driver, or a node back from a silence (it may have restarted): positions restart
        generation = (self.motors.generation, ms.left.position_epoch, ms.right.position_epoch)
        if generation != self._motor_generation:
            self._motor_generation = generation
            self.odometry.rebase()
        max_age = cfg.safety.encoders.max_age  # an old estimate is no measurement: skipped, NaN
        fresh = [w.encoder_age <= max_age for w in (ms.left, ms.right)]
        positions = [w.position if ok else None for w, ok in zip((ms.left, ms.right), fresh, strict=True)]
        self.odometry.update(positions[0], positions[1], now)
        pose = self.odometry.pose
        self.pose_history.add(now, pose)
        wheel_speeds = np.array([_or_nan(w.velocity) if ok else math.nan
                                 for w, ok in zip((ms.left, ms.right), fresh, strict=True)])
        v, w = (float(x) for x in wheels_to_twist(wheel_speeds, cfg.planning.robot.half_track))
        self.ultrasonic.motion(now, v, w)  # the plausibility checks need the robot's motion
        ranges = self.ultrasonic.ranges(now)
        detection = self.camera_worker.take() if self.camera_worker is not None else None
        obstacles = self.pipeline.update_with_detection(now, pose, ranges, detection)
        self.ultrasonic.cross_check(self.pipeline.doubts)
        self.last_obstacles = obstacles
        return Reading(stamp, ms, pose, wheel_speeds, (v, w), obstacles)

    def _update(self, now: float, r: Reading) -> tuple[Command, Limits, np.ndarray]:
        """Safety policies, motor supervision, the controller's step: (command, limits, wheel speeds to send)."""
        assert self.motors is not None and self.ultrasonic is not None
        cfg = self.config
        if self._stop_pending:
            self.stop_motion(self._stop_pending)
        if self.safety_state.latched and not self.motors.estopped:
            self._apply_latch()  # engaged from the command server thread
        limits = Limits()
        us_ages = {name: port.health.age(now) for name, port in self.ultrasonic.ports.items()}
        cam_age = self.camera.health.age(now) if self.camera is not None else None
        ms = r.motors_state
        encoder_age = max(ms.left.encoder_age, ms.right.encoder_age)
        degraded = self.ultrasonic.degraded(now)
        cam_doubt = self.camera.health.degraded_reason(now) if self.camera is not None else None
        if cam_doubt is not None:
            degraded["camera"] = cam_doubt
        self.reporter.degraded_events(degraded)
        for change in self.stale.evaluate(us_ages, cam_age, encoder_age, limits, degraded=degraded):
            self.reporter.stale_event(change)
        driving = (self.goal is not None and not self.goal_reached and not self.unreachable_reason) or self.jog.active(now)
        at_start = cfg.control.activate == "at_start" and not self.restart_hold
        want_armed = not self.motors.estopped and not self.safety_state.latched and (driving or at_start)
        still = bool(np.all(np.nan_to_num(np.abs(r.wheel_speeds)) < _STILL) and np.all(np.abs(self.last_command) < 1e-3))
        self.motors.update(now, ms, want_armed=want_armed, wheels_still=still)
        if self.motors.axis_estop and not self.safety_state.latched:  # the axes' own ESTOP_REQUESTED
            self.safety_state.engage(self.motors.axis_estop, EstopSource.BUS)
            self._apply_latch()
        if self.motors.estopped or self.safety_state.latched:
            limits.stop("e-stop latched")
        elif self.motors.fault or self.motors.latched:
            limits.stop(f"motor fault: {self.motors.fault or 'latched'}")

        goal = None if self.motors.estopped or self.safety_state.latched else self.goal
        cmd = self.controller.step(Observation(now, r.pose, r.wheel_speeds, r.obstacles, goal))
        cmd = self.jog.apply(now, r.pose, r.obstacles, cmd, self.controller)  # while a cmd/jog holds (jog.py)
        self._follow(cmd, r.pose)
        max_delta = cfg.planning.robot.wheel_accel_max * cfg.control.period
        u = shape_command(cmd.wheel_speeds, self.last_command, limits, max_delta)
        if not self.motors.ready:
            u = np.zeros(2)  # still written while the driver is active: it feeds the axes' watchdog
        return cmd, limits, u

    def _write(self, u: np.ndarray) -> None:
        """The wheel command [m/s] to the motors (also what feeds the axes' watchdog)."""
        assert self.motors is not None
        self.motors.send(float(u[0]), float(u[1]))
        self.last_command = u

    def _report_cycle(self, now: float, r: Reading, cmd: Command, u: np.ndarray) -> None:
        assert self.motors is not None and self.ultrasonic is not None and self.pipeline is not None
        report = CycleReport(r.stamp, now, self.cycle, r.motors_state, r.pose, r.twist, r.wheel_speeds, u, cmd,
                             r.obstacles, self.mode, self.reason, self.goal)
        health = HealthSources(self.motors, self.ultrasonic, self.camera, self.camera_worker, self.pipeline,
                               self.controller, self.stale, self.odometry, self.stats, self.watchdog,
                               self.command_server, self.unreachable_reason, self.counters["cycle_errors"])
        self.reporter.cycle(report, health)

    def _follow(self, cmd: Command, pose: np.ndarray) -> None:
        """Goal events: reached by the shared goal checker (odometry pose), unreachable by the controller."""
        if self.goal is None:
            return
        if self.goal_checker.check(pose, self.goal).reached and not self.goal_reached:
            self.goal_reached = True
            self._time_to_goal = time.monotonic() - self._goal_since
            g = self.goal
            self._event("goal_reached", f"goal ({g.x:g}, {g.y:g}) reached in {self._time_to_goal:.1f} s",
                        data={"x": g.x, "y": g.y, "time_s": round(self._time_to_goal, 3)})
        elif cmd.status == "unreachable" and not self.unreachable_reason:
            self.unreachable_reason = cmd.diagnostics.reason or "no collision-free path"
            g = self.goal
            self._event("goal_unreachable", f"goal ({g.x:g}, {g.y:g}) unreachable: {self.unreachable_reason}", Severity.WARNING,
                        {"x": g.x, "y": g.y, "reason": self.unreachable_reason})
        elif cmd.status == "navigating" and self.unreachable_reason:
            # the controller withdrew its verdict: the map it was proven on changed (a route re-opened)
            g = self.goal
            self._event("goal_accepted", f"goal ({g.x:g}, {g.y:g}) reachable again (was: {self.unreachable_reason})",
                        data={"x": g.x, "y": g.y})
            self.unreachable_reason = ""

    def _mode(self, cmd: Command, limits: Limits) -> tuple[Mode, str]:
        assert self.motors is not None
        if self.motors.estopped or self.safety_state.latched:
            latch = self.safety_state.latch
            return Mode.ESTOP, f"e-stop latched ({latch.source}: {latch.reason}): send cmd/resume" if latch else \
                "e-stop latched: send cmd/resume"
        if self.motors.fault or self.motors.latched:
            return Mode.FAULT, f"motors: {self.motors.fault or 'fault latched: send cmd/resume'}"
        if self.goal is None:
            if self.restart_hold:
                return Mode.IDLE, f"disarmed after a restart: {self.restart_hold}; send cmd/goal or cmd/resume"
            return (Mode.STOPPED, self.stopped_reason) if self.stopped_reason else (Mode.IDLE, "")
        if self.unreachable_reason:
            return Mode.UNREACHABLE, self.unreachable_reason
        if self.goal_reached:
            return Mode.GOAL_REACHED, ""
        if limits.hold:
            return Mode.BRAKING, limits.reason
        if not self.motors.ready:
            return Mode.NAVIGATING, "arming the motors"
        reason = "; ".join(r for r in (cmd.diagnostics.reason, limits.reason) if r)
        return (Mode.BRAKING if cmd.status == Mode.BRAKING else Mode.NAVIGATING), reason

    # ================================================================== verdicts
    def _verdict(self, now: float) -> None:
        if self.sim is not None and self.cycle % 5 == 0:
            truth = self.sim.truth()
            if truth.collided and not self._collision_logged:
                self._collision_logged = True
                log.error("sim: collision at t=%.2f s (min clearance %.3f m)", truth.collision_time or truth.time, truth.min_clearance)
                if self.until_goal:
                    self._finish(Outcome.COLLISION, f"footprint contact at t={truth.collision_time or truth.time:.2f} s")
        if not self.until_goal or self._outcome:
            return
        if self.goal_reached:
            self._finish(Outcome.REACHED, "")
        elif self.unreachable_reason:
            self._finish(Outcome.UNREACHABLE, self.unreachable_reason)
        elif self.timeout is not None and now - self._ready_at > self.timeout:
            self._finish(Outcome.TIMEOUT, f"no verdict within {self.timeout:g} s")

    def _finish(self, outcome: Outcome, reason: str) -> None:
        if not self._outcome:
            self._outcome, self._outcome_reason = outcome, reason
            self.request_stop(f"--until-goal: {outcome}")

    # ================================================================== events
    def _event(self, kind: str, message: str, severity: Severity | str = Severity.INFO,
               data: dict[str, Any] | None = None) -> None:
        self.reporter.event(kind, message, severity, data)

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
        if self.sim is not None:
            with contextlib.suppress(Exception):
                axes = self.sim.axis_states()
                log.info("sim: twin axes after stop: %s", ", ".join(f"node {n} {s}" for n, s in axes.items()))
        stop_s = loop.time() - t0
        self._build_summary(loop.time())
        self._event("shutdown", f"robotd stopped ({reason}); wheels stopped and axes idle in {stop_s:.2f} s",
                    data={"outcome": self.summary.outcome, "stop_s": round(stop_s, 3)})
        log.info("wheels stopped in %.3f s after the stop request", stop_s)
        await asyncio.gather(*(asyncio.to_thread(f) for f in self._closers()), return_exceptions=True)
        if self.recorder is not None:
            with contextlib.suppress(Exception):
                self.recorder.close()
        for exporter in self.exporters:
            with contextlib.suppress(Exception):
                exporter.close()
        if self.sim is not None:
            with contextlib.suppress(Exception):
                await asyncio.to_thread(self.sim.stop)
        if self._clean_exit():
            self.safety_state.mark_clean_exit()
        self.notifier.close()

    def _clean_exit(self) -> bool:
        """A stop that leaves nothing to distrust: asked for (signal, --until-goal), not giving up.

        A failed start-up keeps the previous run's verdict (an unclean run stays unclean)."""
        if self.exit_code:
            return False
        if self.ready.is_set():
            return bool(self._stop_reason)
        return not self.safety_state.previous_unclean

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
            s.outcome = Outcome.INTERRUPTED if self.until_goal else Outcome.STOPPED
            s.reason = self._stop_reason
        s.run_time_s = max(0.0, now - self._ready_at) if self._ready_at else 0.0
        s.time_to_goal_s = self._time_to_goal
        s.cycles = st.cycles
        s.step_ms_p50, s.step_ms_p99, s.step_ms_max = st.step_ms(50), st.step_ms(99), st.max_step_ms if st.cycles else None
        s.step_ms_p99_without_adoption, s.adopting_cycles = st.step_ms_without_adoption(99), st.adopting_cycles
        s.cycle_ms_p50, s.cycle_ms_p99, s.cycle_ms_max = st.cycle_ms(50), st.cycle_ms(99), st.max_cycle_ms if st.cycles else None
        s.overruns, s.deadline_misses, s.skipped_slots = st.overruns, st.deadline_misses, st.skipped_slots
        s.path_length_m, s.path_length_source = self.odometry.distance, "odometry"
        pose = self.odometry.pose
        if self.goal is not None:
            s.final_goal_distance_m = math.hypot(self.goal.x - pose[0], self.goal.y - pose[1])
        if self.sim is not None:
            with contextlib.suppress(Exception):
                truth = self.sim.truth()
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
