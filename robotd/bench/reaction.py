"""robotd-bench reaction: a static disc appears in front of a robot driving at full speed.

Open field (30 m x 10 m), the robot drives along y = 5 toward a goal 26 m ahead; once it holds its
top speed past x = 6 m, a disc (r 0.3 m) appears on its path `gap` metres ahead of the footprint's
front. Measured from that control step: `first_response_steps`, which command after the appearance
(1: the first one computed with the disc in view) is the first that decelerates (v at least 0.02 m/s below the command at appearance) or turns (|ω| above
0.05 rad/s); `first_response_s` the same in seconds; `contact` and `min_clearance_m` between the
footprint and the disc over the next 6 s.

Plans: `inline` (the plan is computed inside the step, as the benchmarks do) or `async` (as the
daemon's worker: a plan submitted at one step is delivered `--async-delay` control periods later,
in simulated time, so the runs are reproducible).

Perception: `ideal` (the controller sees the disc from the step it appears; the disc is not in the
World's physics, so contact is judged here, from the footprint and the disc). The `sensors` mode
needs an obstacle that appears inside the twin's world, which the World does not model (its
obstacles exist from t = 0): those records are left out and the report says so.
Figures printed and written as JSON, never asserted.
"""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

import numpy as np
import shapely

from firmware_sim.world.scenario import scenario_from_toml
from firmware_sim.world.world import World
from robotd.bench.world_obstacles import ideal_obstacles
from robotd.planning.controller import Controller
from robotd.planning.global_planner import GlobalPlanner
from robotd.planning.kinematics import wheels_to_twist
from robotd.planning.obstacles import ObstacleSet
from robotd.planning.params import ControllerParams
from robotd.planning.plan_runner import InlineRunner, PlanRequest, PlanResult, _run
from robotd.planning.types import Goal, Observation

from .report import table

GAPS = (1.5, 1.0, 0.8, 0.6)
RADIUS = 0.3
FIELD = """
name = "reaction_field"
description = "open field for the sudden-obstacle benchmark"
world = { width = 30.0, height = 10.0 }
start = { x = 2.0, y = 5.0, yaw = 0.0 }
goal = { x = 28.0, y = 5.0, tolerance = 0.3 }
time_limit = 120.0
"""


class DelayedRunner:
    """A plan runner in simulated time: the plan is computed at submit and delivered `delay`
    polls later (the daemon's worker process, made reproducible)."""

    def __init__(self, delay: int) -> None:
        self.delay = delay
        self._pending: tuple[int, PlanResult] | None = None

    def submit(self, planner: GlobalPlanner, request: PlanRequest) -> bool:
        if self._pending is not None:
            return False
        self._pending = (self.delay, _run(planner, request))
        return True

    def poll(self) -> PlanResult | None:
        if self._pending is None:
            return None
        left, result = self._pending
        if left > 0:
            self._pending = (left - 1, result)
            return None
        self._pending = None
        return result

    @property
    def busy(self) -> bool:
        return self._pending is not None

    def close(self) -> None:
        self._pending = None


def run_case(gap: float, plans: str, async_delay: int, seed: int = 0) -> dict[str, Any]:
    scenario = scenario_from_toml(FIELD, "reaction_field")
    world = World(scenario, seed=seed)
    params = ControllerParams(seed=seed, workspace=(0.0, 0.0, world.width, world.height))
    runner = InlineRunner() if plans == "inline" else DelayedRunner(async_delay)
    ctl = Controller(params, runner=runner)
    goal = Goal(scenario.goal.x, scenario.goal.y, tolerance=scenario.goal.tolerance)
    front = 0.5 * params.robot.length
    disc: ObstacleSet | None = None
    disc_shape = None
    appeared_step = None
    v_at = 0.0
    response = None
    min_clear = math.inf
    step = 0
    while world.time < 60.0:
        walls = ideal_obstacles(world)
        seen = walls if disc is None else ObstacleSet.concat([walls, disc])
        cmd = ctl.step(Observation(world.time, world.robot_pose, world.encoder_speeds(), seen, goal))
        if appeared_step is not None and response is None and (cmd.v < v_at - 0.02 or abs(cmd.omega) > 0.05):
            response = step - appeared_step + 1  # the n-th command computed after the appearance
        world.step(params.control_period, cmd.wheel_speeds)
        step += 1
        pose = world.robot_pose
        v, _ = wheels_to_twist(world.wheel_speeds, params.robot.half_track)
        if disc is None and pose[0] >= 6.0 and v >= 0.97 * params.robot.v_max:
            ahead = pose[:2] + (front + gap + RADIUS) * np.array([math.cos(pose[2]), math.sin(pose[2])])
            disc = ObstacleSet.circles(ahead[None], RADIUS)
            disc_shape = shapely.Point(ahead).buffer(RADIUS, quad_segs=32)
            appeared_step, v_at = step, cmd.v
        if disc_shape is not None and appeared_step is not None:
            min_clear = min(min_clear, float(shapely.Polygon(world.footprint()).distance(disc_shape)))
            if step - appeared_step >= 60:
                break
    return {
        "perception": "ideal",
        "plans": plans,
        "gap_m": gap,
        "first_response_steps": response,
        "first_response_s": None if response is None else response * params.control_period,
        "contact": bool(min_clear <= 0.0),
        "min_clearance_m": min_clear if math.isfinite(min_clear) else None,
    }


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("reaction", help="a disc appears ahead of the robot at full speed: first response, contact")
    p.add_argument("--gap", type=float, action="append", help=f"default {GAPS}")
    p.add_argument("--async-delay", type=int, default=3, help="control periods an async plan takes (default 3)")
    p.add_argument("--json", metavar="FILE")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    records = [run_case(g, plans, args.async_delay) for plans in ("inline", "async") for g in (args.gap or GAPS)]
    rows = [[r["perception"], r["plans"], f"{r['gap_m']:.1f}", str(r["first_response_steps"]),
             "-" if r["first_response_s"] is None else f"{r['first_response_s']:.1f}", str(r["contact"]),
             f"{r['min_clearance_m']:.3f}"] for r in records]
    print(table(["perception", "plans", "gap [m]", "first response [steps]", "[s]", "contact", "min clearance [m]"], rows))
    print("target: first response <= 2 steps and no contact for every gap >= 0.8 m; sensors mode not measured "
          "(the World has no obstacle that appears mid-run)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(records, f, indent=1)
    return 0
