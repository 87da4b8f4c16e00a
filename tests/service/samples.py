"""Valid sample telemetry messages, one per topic, for the service tests."""

from __future__ import annotations

from typing import Any

from robotd.service import messages as m


def state(robot_id: str = "r1", x: float = 1.0, cycle: int = 0, stamp_ns: int = 1_700_000_000_000_000_000) -> m.StateMsg:
    return m.StateMsg(
        robot_id=robot_id,
        stamp_ns=stamp_ns + cycle * 100_000_000,
        pose=m.Pose2D(x=x, y=2.0, yaw=0.5),
        velocity=m.Twist2D(v=0.3, omega=0.1),
        wheel_speeds=m.WheelPair(left=0.28, right=0.32),
        wheel_command=m.WheelPair(left=0.29, right=0.31),
        mode="navigating",
        goal=m.GoalInfo(x=10.0, y=12.0, yaw=None, tolerance=0.3),
        distance_to_goal=13.0,
        step_ms=4.2,
        cycle=cycle,
    )


def obstacles(robot_id: str = "r1", stamp_ns: int = 1_700_000_000_000_000_000) -> m.ObstaclesMsg:
    return m.ObstaclesMsg(
        robot_id=robot_id,
        stamp_ns=stamp_ns,
        obstacles=[
            m.Obstacle(x=5.0, y=5.0, h1=1.0, h2=1.0, m=1, n=1, yaw=0.0, vx=0.0, vy=0.0),
            m.Obstacle(x=8.0, y=3.0, h1=1.5, h2=0.5, m=2, n=2, yaw=0.3, vx=0.1, vy=0.0),
        ],
    )


def plan(robot_id: str = "r1", stamp_ns: int = 1_700_000_000_000_000_000) -> m.PlanMsg:
    return m.PlanMsg(
        robot_id=robot_id,
        stamp_ns=stamp_ns,
        global_path=[(1.0, 2.0), (4.0, 7.0), (10.0, 12.0)],
        local_trajectory=[(1.0, 2.0, 0.5), (1.1, 2.05, 0.52)],
        replanned=True,
        replan_ms=120.0,
        min_pseudo_distance=3.2,
        qp_status="solved",
        xi=0.1,
    )


def ultrasonic(robot_id: str = "r1", stamp_ns: int = 1_700_000_000_000_000_000) -> m.UltrasonicMsg:
    return m.UltrasonicMsg(
        robot_id=robot_id,
        stamp_ns=stamp_ns,
        readings=[
            m.UltrasonicReading(name="front", range_m=2.5, state="ok", age_s=0.05),
            m.UltrasonicReading(name="left", range_m=None, state="stale", age_s=1.5),
        ],
    )


def health(robot_id: str = "r1", stamp_ns: int = 1_700_000_000_000_000_000) -> m.HealthMsg:
    return m.HealthMsg(
        robot_id=robot_id,
        stamp_ns=stamp_ns,
        overall="stale",
        components=[
            m.ComponentHealth(name="motors", state="ok", age_s=0.01, fault=None, counters={"updates": 100}),
            m.ComponentHealth(name="ultrasonic/left", state="stale", age_s=1.5, fault=None, counters={"bad_checksum": 2}),
        ],
        loop=m.LoopHealth(period_s=0.1, cycles=100, overruns=1, last_cycle_ms=8.0, max_cycle_ms=130.0),
        telemetry={"published": 500},
    )


def event(robot_id: str = "r1", stamp_ns: int = 1_700_000_000_000_000_000) -> m.EventMsg:
    return m.EventMsg(
        robot_id=robot_id, stamp_ns=stamp_ns, kind="goal_accepted", message="goal (10, 12)", data={"x": 10.0, "y": 12.0}
    )


def all_topics(robot_id: str = "r1") -> dict[str, Any]:
    """One valid message per telemetry topic."""
    return {
        "state": state(robot_id),
        "obstacles": obstacles(robot_id),
        "plan": plan(robot_id),
        "sensors/ultrasonic": ultrasonic(robot_id),
        "health": health(robot_id),
        "events": event(robot_id),
    }
