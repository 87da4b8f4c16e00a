"""One closed-loop navigation run: the World's physics, a perception mode, and the Controller.

The loop (simulated time, no wall clock involved):

    every control period (ControllerParams.control_period, 0.1 s):
        perception(world) -> pose, wheel speeds, obstacles       (mode "ideal": true pose, encoder
                                                                 speeds, World.ideal_obstacles())
        command = controller.step(Observation(...))             (the project's only control path)
        world.step(control_period, command.wheel_speeds)         (physics substeps, obstacles move)

The run ends at the first of: reached (true distance to the goal <= its tolerance), collision
(first footprint contact), unreachable (the controller says so), timeout (scenario time_limit).
Perception modes are pluggable: register_perception(name, factory) where factory(world, seed)
returns a callable world -> Perceived.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from firmware_sim.world import Scenario, World
from firmware_sim.world.reference_path import ReferencePath
from robotd.planning.controller import Controller
from robotd.planning.goal_checker import check_goal
from robotd.planning.kinematics import wheels_to_twist
from robotd.planning.obstacles import FloatArray, ObstacleSet
from robotd.planning.params import ControllerParams
from robotd.planning.types import Goal, Observation

from . import nav_metrics as m
from .robot_setup import BenchRobot, SensorSetup
from .world_obstacles import ideal_obstacles

PLANNERS = ("classic-dwa", "dwa-mpa", "dwa-impa")
STATUSES = ("reached", "collision", "timeout", "unreachable")


@dataclass(frozen=True)
class Perceived:
    """What the controller is told: pose (3,) [m, m, rad], wheel speeds (2,) [m/s], obstacles (true size)."""

    pose: FloatArray
    wheel_speeds: FloatArray
    obstacles: ObstacleSet


Perception = Callable[[World], Perceived]
PerceptionFactory = Callable[[World, int, SensorSetup], Perception]


def _ideal(world: World, seed: int, setup: SensorSetup) -> Perception:
    def observe(w: World) -> Perceived:
        return Perceived(w.robot_pose, w.encoder_speeds(), ideal_obstacles(w))

    return observe


PERCEPTION_MODES: dict[str, PerceptionFactory] = {"ideal": _ideal}


def register_perception(name: str, factory: PerceptionFactory) -> None:
    """Add a perception mode (e.g. "sensors": simulated ultrasonic + camera + tracker + odometry);
    its factory gets the world, the seed and the robot's SensorSetup (which "ideal" ignores)."""
    PERCEPTION_MODES[name] = factory


def controller_params(
    planner: str, seed: int, scenario: Scenario, overrides: dict[str, Any] | None = None,
    robot: BenchRobot | None = None,
) -> ControllerParams:
    """The controller's configuration for a run: defaults (or the robot's [planning]), the
    planner, the seed and the field's size.

    overrides: nested dict merged on top (e.g. {"global_planner": {"mpa": {"iterations": 30}}}).
    """
    base = ControllerParams().model_dump()
    _merge(base, (robot or BenchRobot()).planning)
    base.update(planner=planner, seed=seed, workspace=(0.0, 0.0, scenario.world.width, scenario.world.height))
    _merge(base, overrides or {})
    return ControllerParams.model_validate(base)


def _merge(into: dict[str, Any], extra: dict[str, Any]) -> None:
    for k, v in extra.items():
        if isinstance(v, dict) and isinstance(into.get(k), dict):
            _merge(into[k], v)
        else:
            into[k] = v


def run_episode(
    scenario: Scenario,
    planner: str,
    seed: int,
    perception: str = "ideal",
    reference: ReferencePath | None = None,
    overrides: dict[str, Any] | None = None,
    record_trajectory: bool = True,
    robot: BenchRobot | None = None,
) -> dict[str, Any]:
    """Run one scenario with one planner and seed; returns the run's JSON-ready record.

    reference: the scenario's reference path (for reference_length_m and reference_deviation_m).
    overrides: controller parameter overrides (see controller_params). robot: the robot a daemon
    configuration describes (robot_setup; default: the shipped robot at 10 Hz).
    """
    robot = robot or BenchRobot()
    if perception not in PERCEPTION_MODES:
        raise ValueError(f"unknown perception mode {perception!r} (known: {', '.join(sorted(PERCEPTION_MODES))})")
    wall0 = time.perf_counter()
    world = World(scenario, seed=seed)
    params = controller_params(planner, seed, scenario, overrides, robot)
    ctl = Controller(params)
    observe = PERCEPTION_MODES[perception](world, seed, robot.sensors)
    g = scenario.goal
    goal = Goal(g.x, g.y, yaw=g.yaw, tolerance=g.tolerance)
    period = params.control_period
    half_track = params.robot.half_track

    rows: list[list[float]] = []
    step_ms: list[float] = []
    replan_ms: list[float] = []
    path_err: list[float] = []
    ref_err: list[float] = []
    statuses: Counter[str] = Counter()
    first_history: list[float] | None = None
    status = "timeout"
    time_to_goal: float | None = None
    steps = 0

    def record_row() -> None:
        v, w = wheels_to_twist(world.wheel_speeds, half_track)
        p = world.robot_pose
        rows.append([world.time, float(p[0]), float(p[1]), float(p[2]), float(v), float(w)])

    record_row()
    while True:
        if check_goal(world.robot_pose, goal, params.yaw_tolerance).reached:  # the daemon's rule, on the truth
            status, time_to_goal = "reached", world.time
            break
        if world.time >= scenario.time_limit - 1e-9:
            break
        seen = observe(world)
        cmd = ctl.step(Observation(world.time, seen.pose, seen.wheel_speeds, seen.obstacles, goal))
        steps += 1
        d = cmd.diagnostics
        statuses[cmd.status] += 1
        step_ms.append(d.step_ms)
        if d.replanned:
            replan_ms.append(d.replan_ms)
            if first_history is None and "mpa_history" in d.extra:
                first_history = [float(x) for x in d.extra["mpa_history"]]
        pos = world.robot_pose[:2]
        path_err.append(m.point_to_polyline(pos, ctl.global_path) if len(ctl.global_path) else math.inf)
        if reference is not None:
            ref_err.append(m.point_to_polyline(pos, reference.path))
        if cmd.status == "unreachable":
            status = "unreachable"
            break
        world.step(period, cmd.wheel_speeds)
        record_row()
        if world.collided:
            status = "collision"
            break

    traj = np.array(rows)
    length = world.distance_travelled
    ref_len = None if reference is None else reference.length
    return {
        "scenario": scenario.name,
        "planner": planner,
        "perception": perception,
        "robot": robot.source,
        "seed": seed,
        "expect": scenario.expect,
        "status": status,
        "collision": world.collided,
        "collision_time_s": world.collision_time,
        "min_clearance_m": world.min_clearance,
        "time_to_goal_s": time_to_goal,
        "sim_time_s": world.time,
        "final_goal_distance_m": world.goal_distance(),
        "path_length_m": length,
        "reference_length_m": ref_len,
        # the run stops within the goal tolerance: count the rest of the way so the ratio is >= 1
        "path_ratio": ((length + world.goal_distance()) / ref_len) if (ref_len and status == "reached") else None,
        "smoothness_rad_per_m": m.smoothness(traj[:, 3], length),
        "turn_in_place_rad": m.turn_in_place(traj[:, 3], traj[:, 4]),
        "control_error_m": m.rms(path_err),
        "control_error_max_m": m.percentile(path_err, 100),
        "reference_deviation_m": m.rms(ref_err),
        "step_ms_p50": m.percentile(step_ms, 50),
        "step_ms_p99": m.percentile(step_ms, 99),
        "step_ms_max": m.percentile(step_ms, 100),
        "replan_ms_p50": m.percentile(replan_ms, 50),
        "replans": len(replan_ms),
        "control_steps": steps,
        "controller_statuses": dict(statuses),
        "first_plan_history": first_history,
        "global_path": np.round(ctl.global_path[::5], 3).tolist(),
        "rejected_world_steps": world.rejected_steps,
        "wall_s": time.perf_counter() - wall0,
        "step_ms": [round(x, 3) for x in step_ms],
        "path_error_m": [round(x, 4) if math.isfinite(x) else None for x in path_err],
        "trajectory": np.round(traj, 4).tolist() if record_trajectory else [],
    }


def finite_or_none(x: float | None) -> float | None:
    """JSON has no inf/nan: map them to None."""
    return None if x is None or not math.isfinite(x) else x
