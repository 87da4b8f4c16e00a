"""Telemetry messages and commands of robotd: pydantic models, zenoh keys, JSON schemas.

Every telemetry message is a JSON object published under ``robot/<robot_id>/<topic>`` and carries
``schema_version`` (``SCHEMA_VERSION``), ``robot_id`` and ``stamp_ns`` (nanoseconds since the Unix
epoch, when the data was taken). Units are SI, frames follow REP-103/105: positions in the ``odom``
frame [m], yaw counter-clockwise from +x [rad], wheel speeds are rim speeds [m/s], [left, right].
Quantities that can be unknown are ``null`` (never NaN or infinity: JSON has neither).

Commands are zenoh queries on ``robot/<robot_id>/cmd/<name>`` with a JSON payload; the reply is a
``CommandReply``. ``TELEMETRY`` and ``COMMANDS`` map topic and command names to their models; the
JSON schemas (``json_schema``) go into MCAP recordings and the documentation.
"""

from __future__ import annotations

import re
import time
from typing import Any, Final, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from robotd.planning.obstacles import ObstacleSet
from robotd.planning.types import Diagnostics

from .modes import Mode, Severity

SCHEMA_VERSION: Final = 1

#: A robot id is one zenoh key chunk without wildcards or special characters.
ROBOT_ID_PATTERN = r"^[A-Za-z0-9_\-]{1,64}$"
_ROBOT_ID_RE = re.compile(ROBOT_ID_PATTERN)

ComponentState = Literal["ok", "degraded", "stale", "fault", "down"]
EventKind = Literal[
    "started",
    "ready",
    "goal_accepted",
    "goal_reached",
    "goal_unreachable",
    "stopped",
    "resumed",
    "estop",
    "fault",
    "fault_cleared",
    "sensor_stale",
    "sensor_recovered",
    "sensor_degraded",
    "command_rejected",
    "restart_hold",
    "cycle_error",
    "cycle_failures",
    "loop_late",
    "insecure",
    "shutdown",
]


def now_ns() -> int:
    """Nanoseconds since the Unix epoch (the ``stamp_ns`` clock)."""
    return time.time_ns()


def valid_robot_id(robot_id: str) -> bool:
    return bool(_ROBOT_ID_RE.match(robot_id))


def telemetry_key(robot_id: str, topic: str) -> str:
    """``robot/<robot_id>/<topic>``."""
    return f"robot/{robot_id}/{topic}"


def command_key(robot_id: str, name: str) -> str:
    """``robot/<robot_id>/cmd/<name>``."""
    return f"robot/{robot_id}/cmd/{name}"


def _finite(value: float) -> float | None:
    return float(value) if np.isfinite(value) else None


# --------------------------------------------------------------------------- building blocks
class _Part(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class Pose2D(_Part):
    x: float = Field(description="position x [m] (odom frame)")
    y: float = Field(description="position y [m] (odom frame)")
    yaw: float = Field(description="heading [rad], counter-clockwise from +x")


class Twist2D(_Part):
    v: float = Field(description="forward speed [m/s]")
    omega: float = Field(description="yaw rate [rad/s], counter-clockwise positive")


class WheelPair(_Part):
    left: float = Field(description="left wheel rim speed [m/s]")
    right: float = Field(description="right wheel rim speed [m/s]")


class GoalInfo(_Part):
    x: float = Field(description="goal x [m] (odom frame)")
    y: float = Field(description="goal y [m] (odom frame)")
    yaw: float | None = Field(None, description="final heading [rad]; null: any")
    tolerance: float = Field(gt=0, description="reached when the distance to the goal is within this [m]")


class Obstacle(_Part):
    """Superquadric |x'/h1|^(2m) + |y'/h2|^(2n) <= 1 (eq 11); a circle is h1 = h2 = r, m = n = 1."""

    x: float = Field(description="centre x [m] at stamp_ns (odom frame)")
    y: float = Field(description="centre y [m] at stamp_ns (odom frame)")
    h1: float = Field(gt=0, description="semi-axis along the obstacle's x [m]")
    h2: float = Field(gt=0, description="semi-axis along the obstacle's y [m]")
    m: float = Field(ge=1, description="exponent along x (1 = ellipse)")
    n: float = Field(ge=1, description="exponent along y (1 = ellipse)")
    yaw: float = Field(description="orientation of the obstacle's x axis [rad]")
    vx: float = Field(description="centre velocity x [m/s]")
    vy: float = Field(description="centre velocity y [m/s]")


class UltrasonicReading(_Part):
    name: str = Field(description="sensor name from the configuration, e.g. front_left")
    range_m: float | None = Field(description="newest range [m]; null: no echo or no data")
    state: ComponentState = Field(description="the sensor driver's health state")
    age_s: float | None = Field(description="age of the newest reading [s]; null: never read")


class ComponentHealth(_Part):
    """One component's health, as ``hal.health.Health.snapshot()`` gives it."""

    name: str = Field(description="component name, e.g. motors, ultrasonic/front, camera, planner")
    state: ComponentState = Field(
        description="ok | degraded (data arrives but is doubted) | stale (no fresh data) | fault | down (never heard from)"
    )
    age_s: float | None = Field(description="seconds since the component's last good data; null: never")
    fault: str | None = Field(description="fault reason; null when not faulted")
    degraded: str | None = Field(None, description="why the data is doubted; null when it is not")
    counters: dict[str, int] = Field(description="event counters, e.g. updates, bad_checksum, dropped")


class LoopHealth(_Part):
    period_s: float = Field(gt=0, description="control period [s] (0.1 at 10 Hz)")
    cycles: int = Field(ge=0, description="control cycles run since start")
    overruns: int = Field(ge=0, description="cycles that missed their deadline")
    last_cycle_ms: float = Field(ge=0, description="duration of the last cycle [ms]")
    max_cycle_ms: float = Field(ge=0, description="longest cycle since start [ms]")


# --------------------------------------------------------------------------- telemetry
class _Message(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    schema_version: Literal[1] = Field(SCHEMA_VERSION, description="message schema version")
    robot_id: str = Field(pattern=ROBOT_ID_PATTERN, description="the publishing robot's id")
    stamp_ns: int = Field(ge=0, description="time the data was taken [ns since the Unix epoch]")


class StateMsg(_Message):
    """``state``, every control cycle (10 Hz)."""

    frame: Literal["odom", "map"] = Field("odom", description="frame of pose and goal (REP-105)")
    pose: Pose2D = Field(description="estimated pose (odometry)")
    velocity: Twist2D = Field(description="measured body twist from the wheel encoders")
    wheel_speeds: WheelPair = Field(description="measured wheel rim speeds [m/s]")
    wheel_command: WheelPair = Field(description="wheel rim speeds commanded this cycle [m/s]")
    mode: Mode = Field(description="what the robot is doing")
    reason: str = Field("", description="why, when braking, stopped, unreachable or faulted")
    goal: GoalInfo | None = Field(description="the active goal; null: none")
    distance_to_goal: float | None = Field(description="straight-line distance to the goal [m]; null: no goal")
    step_ms: float = Field(ge=0, description="duration of the controller step this cycle [ms]")
    cycle: int = Field(ge=0, description="control cycle counter")


class ObstaclesMsg(_Message):
    """``obstacles``: the perceived obstacles the controller used this cycle (true size, not inflated)."""

    frame: Literal["odom", "map"] = Field("odom", description="frame of the obstacles (REP-105)")
    obstacles: list[Obstacle] = Field(description="perceived obstacles")

    @classmethod
    def from_obstacle_set(
        cls, robot_id: str, stamp_ns: int, obstacles: ObstacleSet, frame: Literal["odom", "map"] = "odom"
    ) -> ObstaclesMsg:
        """Build from the planning core's ``ObstacleSet`` (rows with non-finite values are left out)."""
        rows = np.column_stack(
            [obstacles.center, obstacles.semi_axes, obstacles.exponents, obstacles.yaw, obstacles.velocity]
        ).reshape(-1, 9)
        keys = ("x", "y", "h1", "h2", "m", "n", "yaw", "vx", "vy")
        good = rows[np.isfinite(rows).all(axis=1)]
        return cls(
            robot_id=robot_id,
            stamp_ns=stamp_ns,
            frame=frame,
            obstacles=[Obstacle(**dict(zip(keys, map(float, row), strict=True))) for row in good],
        )


class PlanMsg(_Message):
    """``plan``: the global path and the local trajectory the controller chose this cycle."""

    frame: Literal["odom", "map"] = Field("odom", description="frame of the paths (REP-105)")
    global_path: list[tuple[float, float]] = Field(description="global path waypoints [[x, y], ...] [m]")
    local_trajectory: list[tuple[float, float, float]] = Field(
        description="predicted poses of the chosen command [[x, y, yaw], ...] [m, m, rad]"
    )
    replanned: bool = Field(description="the global path changed this cycle")
    replan_ms: float | None = Field(description="wall time of the last global plan [ms]; null: none yet")
    min_pseudo_distance: float | None = Field(
        description="minimum pseudo distance H over the robot body (eq 13); <0 collision; null: no obstacles"
    )
    qp_status: str = Field(description="safety filter QP outcome, e.g. solved, infeasible, not run")
    xi: float = Field(description="sigmoid avoidance gain ξ (eq 15), 0..1")

    @classmethod
    def from_diagnostics(cls, robot_id: str, stamp_ns: int, diagnostics: Diagnostics) -> PlanMsg:
        """Build from ``robotd.planning.types.Diagnostics`` (non-finite values become null or are dropped)."""
        gp = np.asarray(diagnostics.global_path, dtype=float).reshape(-1, 2)
        lt = np.asarray(diagnostics.local_trajectory, dtype=float).reshape(-1, 3)
        gp = gp[np.isfinite(gp).all(axis=1)]
        lt = lt[np.isfinite(lt).all(axis=1)]
        replan_ms = float(diagnostics.replan_ms)
        xi = float(diagnostics.xi)
        return cls(
            robot_id=robot_id,
            stamp_ns=stamp_ns,
            global_path=[(float(x), float(y)) for x, y in gp],
            local_trajectory=[(float(x), float(y), float(t)) for x, y, t in lt],
            replanned=bool(diagnostics.replanned),
            replan_ms=replan_ms if np.isfinite(replan_ms) and replan_ms > 0 else None,
            min_pseudo_distance=_finite(float(diagnostics.min_pseudo_distance)),
            qp_status=str(diagnostics.qp_status),
            xi=xi if np.isfinite(xi) else 0.0,
        )


class UltrasonicMsg(_Message):
    """``sensors/ultrasonic``: the newest range of each ultrasonic sensor."""

    readings: list[UltrasonicReading] = Field(description="one entry per configured sensor")


class HealthMsg(_Message):
    """``health`` (1 Hz and on every change of a component's state)."""

    overall: ComponentState = Field(description="worst state over the components")
    components: list[ComponentHealth] = Field(description="every HAL driver and service component")
    loop: LoopHealth = Field(description="the 10 Hz control loop")
    telemetry: dict[str, int] = Field(description="telemetry publisher counters (published, dropped_*, invalid)")


class EventMsg(_Message):
    """``events``: one message per event, as it happens."""

    kind: EventKind = Field(description="what happened")
    severity: Severity = Field(Severity.INFO, description="how much it matters")
    message: str = Field(description="one human-readable line")
    data: dict[str, float | int | str | bool | None] = Field(
        default_factory=dict, description="event details, e.g. goal x, y; fault component"
    )


TELEMETRY: dict[str, type[_Message]] = {
    "state": StateMsg,
    "obstacles": ObstaclesMsg,
    "plan": PlanMsg,
    "sensors/ultrasonic": UltrasonicMsg,
    "health": HealthMsg,
    "events": EventMsg,
}


# --------------------------------------------------------------------------- commands
class _Command(BaseModel):
    # strict: "1" or true are not numbers; a client sending them has a bug worth hearing about.
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)

    schema_version: Literal[1] = Field(SCHEMA_VERSION, description="optional; 1 if given")


class GoalCommand(_Command):
    """``cmd/goal``: drive to (x, y); replaces any active goal."""

    x: float = Field(description="goal x [m] (odom frame); inside the configured workspace")
    y: float = Field(description="goal y [m] (odom frame); inside the configured workspace")
    yaw: float | None = Field(None, description="final heading [rad]; omitted: any")
    tolerance: float | None = Field(None, description="arrival radius [m] > 0; omitted: the configured default")


class StopCommand(_Command):
    """``cmd/stop``: brake to a stop and drop the goal."""

    reason: str = Field("", max_length=200, description="free text for the log")


class ResumeCommand(_Command):
    """``cmd/resume``: release a latched e-stop (the robot stays idle until the next goal)."""

    reason: str = Field("", max_length=200, description="free text for the log")


class EstopCommand(_Command):
    """``cmd/estop``: emergency stop: motors stopped and disarmed, latched until ``cmd/resume``."""

    reason: str = Field("", max_length=200, description="free text for the log")


class JogCommand(_Command):
    """``cmd/jog``: drive this body twist for ``hold`` seconds (repeat it to keep going; robotd.service.jog)."""

    v: float = Field(description="forward speed [m/s] (clamped to the jog limit)")
    omega: float = Field(0.0, description="yaw rate [rad/s], counter-clockwise positive (clamped)")
    hold: float = Field(0.3, gt=0, description="seconds the twist holds after this command; at most 0.5 (dead man)")


COMMANDS: dict[str, type[_Command]] = {
    "goal": GoalCommand,
    "jog": JogCommand,
    "stop": StopCommand,
    "resume": ResumeCommand,
    "estop": EstopCommand,
}


class CommandReply(BaseModel):
    """The reply to every command query."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    schema_version: Literal[1] = Field(SCHEMA_VERSION, description="message schema version")
    robot_id: str = Field(description="the replying robot's id")
    stamp_ns: int = Field(ge=0, description="time of the decision [ns since the Unix epoch]")
    command: str = Field(description="the command name (last key chunk), e.g. goal")
    status: Literal["accepted", "rejected"] = Field(description="the daemon's decision")
    reason: str = Field(description="why (always set when rejected)")
    goal: GoalInfo | None = Field(None, description="the goal as it will be driven (defaults filled in)")


def json_schema(model: type[BaseModel]) -> dict[str, Any]:
    """The JSON schema (draft 2020-12) of a message or command model."""
    return model.model_json_schema()
