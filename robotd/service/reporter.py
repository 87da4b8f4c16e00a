"""The daemon's telemetry reporter: what each cycle publishes, events, health, the systemd status line.

`Reporter` turns what a control cycle produced into the zenoh telemetry (robotd.service.messages,
built by robotd.service.telemetry_builder): ``state`` every cycle, ``obstacles``, ``plan`` and
``sensors/ultrasonic`` at their configured rates, ``health`` on every change of a component's state
and every ``telemetry.health_period``; ``events`` as they happen (also logged, one line each); and
the systemd ``STATUS=`` line when the mode or its reason changes. It never blocks: the publisher
queues (robotd.service.zenoh_link), the notifier sends one datagram.

Frames and units as in the messages: odom (REP-105), SI, wheel pairs [left, right].
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from hal.camera.driver import CameraDriver
from hal.motors.base import MotorsState
from hal.ultrasonic.driver import UltrasonicDriver
from robotd.perception.pipeline import PerceptionPipeline
from robotd.planning.controller import Controller
from robotd.planning.obstacles import ObstacleSet
from robotd.planning.types import Command, Goal

from . import telemetry_builder as tb
from .camera_worker import CameraWorker
from .config import DaemonConfig
from .loop_timing import LoopStats
from .messages import CommandReply, ObstaclesMsg, PlanMsg, now_ns
from .modes import Mode, Severity
from .motor_supervisor import MotorSupervisor
from .odometry import Odometry
from .safety import StaleChange, StaleSensors
from .sdnotify import Notifier, Watchdog

if TYPE_CHECKING:
    from .zenoh_link import CommandServer, TelemetryPublisher

log = logging.getLogger("robotd")

_SEVERITY_LEVEL = {Severity.INFO: logging.INFO, Severity.WARNING: logging.WARNING, Severity.ERROR: logging.ERROR}


@dataclass(frozen=True)
class HealthSources:
    """Everything the ``health`` message reads, as of this cycle."""

    motors: MotorSupervisor
    ultrasonic: UltrasonicDriver
    camera: CameraDriver | None
    camera_worker: CameraWorker | None
    pipeline: PerceptionPipeline
    controller: Controller
    stale: StaleSensors
    odometry: Odometry
    stats: LoopStats
    watchdog: Watchdog
    command_server: CommandServer | None
    unreachable_reason: str
    cycle_errors: int


@dataclass(frozen=True)
class CycleReport:
    """What one cycle did, for the telemetry: stamp [ns], loop time [s], pose (x, y, yaw) [m, m, rad]
    (odom), twist (v [m/s], omega [rad/s]), measured and commanded rim speeds [m/s]."""

    stamp: int
    now: float
    cycle: int
    motors_state: MotorsState
    pose: np.ndarray
    twist: tuple[float, float]
    wheel_speeds: np.ndarray
    wheel_command: np.ndarray
    command: Command
    obstacles: ObstacleSet
    mode: Mode
    reason: str
    goal: Goal | None


class Reporter:
    """Publishes a robot's telemetry and events; `publisher` is set once zenoh is open."""

    def __init__(self, config: DaemonConfig, notifier: Notifier) -> None:
        self.config = config
        self.notifier = notifier
        self.publisher: TelemetryPublisher | None = None
        self._last_health_t = -math.inf
        self._last_health_states: tuple[Any, ...] = ()
        self._degraded: dict[str, str] = {}
        self._last_status: tuple[str, str] = ("", "")
        self._last_status_t = -math.inf

    # ------------------------------------------------------------------ events
    def event(self, kind: str, message: str, severity: Severity | str = Severity.INFO,
              data: Mapping[str, Any] | None = None) -> None:
        """Log one line and publish ``events`` (kind: messages.EventKind)."""
        level = Severity(severity)
        log.log(_SEVERITY_LEVEL[level], "event %s: %s", kind, message)
        if self.publisher is not None:
            self.publisher.publish("events", tb.event_msg(self.config.robot_id, now_ns(), kind, message, level, data))

    def report(self, kind: str, message: str, severity: str, data: dict[str, Any]) -> None:
        """The motor supervisor's report(kind, message, severity, data) hook."""
        self.event(kind, message, severity, data)

    def degraded_events(self, degraded: dict[str, str]) -> None:
        """sensor_degraded when a sensor's data becomes doubted (name -> reason), sensor_recovered
        when it is trusted again."""
        for name in degraded.keys() - self._degraded.keys():
            self.event("sensor_degraded", f"{name} degraded: {degraded[name]}", Severity.WARNING,
                       {"component": name, "reason": degraded[name]})
        for name in self._degraded.keys() - degraded.keys():
            self.event("sensor_recovered", f"{name} trusted again", Severity.INFO, {"component": name})
        self._degraded = dict(degraded)

    def stale_event(self, change: StaleChange) -> None:
        if change.stale:
            heard = "never heard" if math.isinf(change.age) else f"{change.age:.2f} s old"
            what = "stopping" if change.action == "stop" else "slowing down"
            self.event("sensor_stale", f"{change.component} stale ({heard}): {what}", Severity.WARNING,
                       {"component": change.component, "action": change.action})
        else:
            self.event("sensor_recovered", f"{change.component} fresh again", Severity.INFO, {"component": change.component})

    def on_reply(self, reply: CommandReply) -> None:
        """Command server thread: a rejected command becomes an event (the publisher is thread-safe)."""
        if reply.status == "rejected" and self.publisher is not None:
            self.publisher.publish("events", tb.event_msg(
                self.config.robot_id, now_ns(), "command_rejected", f"cmd/{reply.command} rejected: {reply.reason}",
                Severity.WARNING, {"command": reply.command, "reason": reply.reason}))

    # ------------------------------------------------------------------ every cycle
    def cycle(self, r: CycleReport, health: HealthSources) -> None:
        """The cycle's telemetry and, when the mode or reason changed, the systemd status line."""
        self._publish(r, health)
        self._status(r)

    def _publish(self, r: CycleReport, health: HealthSources) -> None:
        pub, rid, tcfg = self.publisher, self.config.robot_id, self.config.telemetry
        if pub is None:
            return
        diag = r.command.diagnostics
        pub.publish("state", tb.state_msg(
            rid, r.stamp, pose=r.pose, twist=r.twist, wheel_speeds=r.wheel_speeds, wheel_command=r.wheel_command,
            mode=r.mode, reason=r.reason, goal=r.goal, step_ms=diag.step_ms, cycle=r.cycle))
        if r.cycle % tcfg.obstacles_every == 0:
            pub.publish("obstacles", ObstaclesMsg.from_obstacle_set(rid, r.stamp, r.obstacles))
        if r.cycle % tcfg.plan_every == 0 or diag.replanned:
            pub.publish("plan", PlanMsg.from_diagnostics(rid, r.stamp, diag))
        if r.cycle % tcfg.ultrasonic_every == 0:
            pub.publish("sensors/ultrasonic", tb.ultrasonic_msg(rid, r.stamp, health.ultrasonic, r.now))
        states = component_states(r.now, r.motors_state, health)
        if states != self._last_health_states or r.now - self._last_health_t >= tcfg.health_period:
            self._last_health_states, self._last_health_t = states, r.now
            pub.publish("health", tb.health_msg(rid, r.stamp, components(r.now, r.motors_state, health), health.stats,
                                                pub.stats()))

    def _status(self, r: CycleReport) -> None:
        key = (str(r.mode), r.reason)
        if key == self._last_status and r.now - self._last_status_t < self.config.telemetry.status_period:
            return
        self._last_status, self._last_status_t = key, r.now
        text = str(r.mode)
        goal = r.goal
        if goal is not None and r.mode in (Mode.NAVIGATING, Mode.BRAKING):
            d = math.hypot(goal.x - r.pose[0], goal.y - r.pose[1])
            text = f"{r.mode} to ({goal.x:g}, {goal.y:g}): {d:.1f} m to go at {r.twist[0]:.2f} m/s"
        elif r.mode is Mode.IDLE:
            text = "idle: waiting for a goal"
        if r.reason:
            text += f" ({r.reason})"
        self.notifier.status(text[:200])


def component_states(now: float, ms: MotorsState, h: HealthSources) -> tuple[Any, ...]:
    """What decides whether health changed (cheap: no counters, no percentiles)."""
    parts: list[Any] = [ms.health.get("state"), bool(h.motors.fault), bool(h.unreachable_reason),
                        "encoders" in h.stale.stale]
    parts.extend(port.health.state(now) for port in h.ultrasonic.ports.values())
    if h.camera is not None:
        parts.append(h.camera.health.state(now))
    return tuple(parts)


def components(now: float, ms: MotorsState, h: HealthSources) -> list[dict[str, Any]]:
    """The ``health`` message's components: motors, each sensor, perception, planner, odometry, loop, commands."""
    comps: list[dict[str, Any]] = []
    motors = dict(ms.health)
    counters = dict(motors.get("counters") or {})
    counters.update({f"supervisor.{k}": v for k, v in h.motors.counters.items()})
    motors["counters"] = counters
    if h.motors.fault and motors.get("state") != "fault":
        motors["state"], motors["fault"] = "fault", h.motors.fault
    comps.append(motors)
    comps.extend(h.ultrasonic.health_snapshot(now))
    if h.camera is not None:
        comps.append(h.camera.health.snapshot(now))
    perception = dict(h.pipeline.stats)
    perception.update({f"tracker.{k}": v for k, v in h.pipeline.tracker.stats.items()})
    if h.camera_worker is not None:
        perception.update(h.camera_worker.counters_snapshot())
    comps.append(tb.component("perception", counters=perception))
    comps.append(tb.component(
        "planner",
        "fault" if h.unreachable_reason else "ok",
        fault=h.unreachable_reason or None,
        counters={"plan_failures": h.controller.failures},
    ))
    odo_state = "stale" if "encoders" in h.stale.stale else "ok"
    comps.append(tb.component("odometry", odo_state, counters=dict(h.odometry.counters)))
    loop_counters = h.stats.counters()
    loop_counters["cycle_errors"] = h.cycle_errors
    loop_counters["watchdog_pings"] = h.watchdog.pings
    loop_counters["watchdog_withheld"] = h.watchdog.withheld
    comps.append(tb.component("control_loop", counters=loop_counters))
    if h.command_server is not None:
        comps.append(tb.component("commands", counters=h.command_server.stats()))
    return comps
