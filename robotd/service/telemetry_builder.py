"""Builds the daemon's telemetry messages (robotd.service.messages) from what a cycle produced.

Pure functions of their arguments: no I/O, no clocks except the stamps passed in. Frames: odom
(REP-105; the daemon's odom frame starts at the configured initial pose, so it equals map), SI
units, wheel pairs [left, right].
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from hal.ultrasonic.driver import UltrasonicDriver
from robotd.planning.types import Goal

from .loop_timing import LoopStats
from .messages import (
    ComponentHealth,
    EventMsg,
    GoalInfo,
    HealthMsg,
    LoopHealth,
    Pose2D,
    StateMsg,
    Twist2D,
    UltrasonicMsg,
    UltrasonicReading,
    WheelPair,
)

#: severity order of component states, worst last
_STATE_RANK = {"ok": 0, "degraded": 1, "stale": 2, "down": 3, "fault": 4}
_MAX_REASON = 400


def _num(value: float, default: float = 0.0) -> float:
    return float(value) if value is not None and math.isfinite(value) else default


def goal_info(goal: Goal | None) -> GoalInfo | None:
    if goal is None:
        return None
    return GoalInfo(x=goal.x, y=goal.y, yaw=goal.yaw, tolerance=goal.tolerance)


def state_msg(
    robot_id: str,
    stamp_ns: int,
    *,
    pose: Sequence[float] | np.ndarray,
    twist: tuple[float, float],
    wheel_speeds: Sequence[float] | np.ndarray,
    wheel_command: Sequence[float] | np.ndarray,
    mode: str,
    reason: str,
    goal: Goal | None,
    step_ms: float,
    cycle: int,
) -> StateMsg:
    """The 10 Hz `state`: pose [m, m, rad] (odom), twist (v [m/s], ω [rad/s]), wheel speeds [m/s].

    Unknown measurements (NaN) are published as 0 with the reason saying why the robot holds.
    """
    x, y, yaw = (_num(v) for v in pose)
    distance = None if goal is None else math.hypot(goal.x - x, goal.y - y)
    return StateMsg(
        robot_id=robot_id,
        stamp_ns=stamp_ns,
        pose=Pose2D(x=x, y=y, yaw=yaw),
        velocity=Twist2D(v=_num(twist[0]), omega=_num(twist[1])),
        wheel_speeds=WheelPair(left=_num(wheel_speeds[0]), right=_num(wheel_speeds[1])),
        wheel_command=WheelPair(left=_num(wheel_command[0]), right=_num(wheel_command[1])),
        mode=mode,
        reason=reason[:_MAX_REASON],
        goal=goal_info(goal),
        distance_to_goal=distance,
        step_ms=max(0.0, _num(step_ms)),
        cycle=cycle,
    )


def component(
    name: str,
    state: str = "ok",
    *,
    age_s: float | None = None,
    fault: str | None = None,
    counters: Mapping[str, int] | None = None,
) -> dict[str, Any]:
    """A daemon component's health in the shape of `hal.health.Health.snapshot()`."""
    return {
        "name": name,
        "state": state,
        "age_s": None if age_s is None or not math.isfinite(age_s) else round(age_s, 4),
        "fault": fault,
        "counters": {k: int(v) for k, v in (counters or {}).items()},
    }


def overall_state(components: Iterable[Mapping[str, Any]]) -> str:
    """Worst state over the components (ok < stale < down < fault); ok when there are none."""
    worst = "ok"
    for c in components:
        s = c.get("state", "ok")
        if _STATE_RANK.get(s, 3) > _STATE_RANK[worst]:
            worst = s if s in _STATE_RANK else "fault"
    return worst


def health_msg(
    robot_id: str,
    stamp_ns: int,
    components: Sequence[Mapping[str, Any]],
    loop: LoopStats,
    telemetry: Mapping[str, int],
) -> HealthMsg:
    """`health`: every component, the loop's counters, the publisher's counters."""
    comps = [ComponentHealth.model_validate(_clean_component(c)) for c in components]
    return HealthMsg(
        robot_id=robot_id,
        stamp_ns=stamp_ns,
        overall=overall_state(components),
        components=comps,
        loop=LoopHealth(
            period_s=loop.period,
            cycles=loop.cycles,
            overruns=loop.deadline_misses,
            last_cycle_ms=loop.last_cycle_ms,
            max_cycle_ms=loop.max_cycle_ms,
        ),
        telemetry={k: int(v) for k, v in telemetry.items()},
    )


def _clean_component(c: Mapping[str, Any]) -> dict[str, Any]:
    age = c.get("age_s")
    return {
        "name": str(c.get("name", "?")),
        "state": c.get("state", "fault") if c.get("state") in _STATE_RANK else "fault",
        "age_s": age if isinstance(age, (int, float)) and math.isfinite(age) else None,
        "fault": None if c.get("fault") is None else str(c["fault"])[:_MAX_REASON],
        "degraded": None if c.get("degraded") is None else str(c["degraded"])[:_MAX_REASON],
        "counters": {str(k): int(v) for k, v in (c.get("counters") or {}).items() if isinstance(v, (int, float))},
    }


def ultrasonic_msg(robot_id: str, stamp_ns: int, driver: UltrasonicDriver, now: float) -> UltrasonicMsg:
    """`sensors/ultrasonic`: the newest range of every sensor with its driver health."""
    readings = []
    for name, port in driver.ports.items():
        latest = port.latest
        snap = port.health.snapshot(now)
        age = None if latest is None else max(0.0, now - latest.stamp)
        readings.append(
            UltrasonicReading(
                name=name,
                range_m=None if latest is None else latest.range_m,
                state=snap["state"],
                age_s=age,
            )
        )
    return UltrasonicMsg(robot_id=robot_id, stamp_ns=stamp_ns, readings=readings)


def event_msg(
    robot_id: str,
    stamp_ns: int,
    kind: str,
    message: str,
    severity: str = "info",
    data: Mapping[str, Any] | None = None,
) -> EventMsg:
    """One `events` message; data values that are not JSON scalars become strings."""
    clean: dict[str, float | int | str | bool | None] = {}
    for k, v in (data or {}).items():
        if isinstance(v, float) and not math.isfinite(v):
            clean[str(k)] = None
        elif v is None or isinstance(v, (bool, int, float, str)):
            clean[str(k)] = v
        else:
            clean[str(k)] = str(v)
    return EventMsg(
        robot_id=robot_id,
        stamp_ns=stamp_ns,
        kind=kind,
        severity=severity,
        message=message[:_MAX_REASON],
        data=clean,
    )
