"""robotd-bench reaction: a static disc appears in front of a robot driving at full speed.

Open field (30 m x 10 m), the robot drives along y = 5 toward a goal 26 m ahead; once it holds its
top speed past x = 6 m, a disc (r 0.3 m) appears on its path `gap` metres ahead of the footprint's
front. Measured from that control step: `first_response_steps`, which command after the appearance
(1: the first one computed with the disc in view) is the first that is slower (by 0.02 m/s) or
turns differently (by 0.05 rad/s) than the command of a control run at the same step: the same
drive, same seed, without the disc (`control_matched`: the two agreed on every command before
the appearance, as they must); `first_response_s` the same in seconds; `contact` and
`min_clearance_m` between the footprint and the disc over the next 6 s.

Plans: `inline` (the plan is computed inside the step, as the benchmarks do) or `async` (as the
daemon's worker: a plan submitted at one step is delivered `--async-delay` control periods later,
in simulated time, so the runs are reproducible).

Perception: `ideal` (the controller sees the disc from the step it appears, as the ideal
obstacle list) or `sensors` (the disc is added to the twin's World, `World.add_obstacle`, and the
controller sees it only through the simulated ultrasonic sensors and camera and the daemon's
perception: robotd.bench.nav_sensors). Contact and clearance are judged here, from the
footprint and the disc. Figures printed and written as JSON, never asserted.
"""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

import numpy as np
import shapely

from firmware_sim.world.scenario import CircleSpec, scenario_from_toml
from firmware_sim.world.world import World
from robotd.bench.nav_sensors import sensors_perception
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


def _drive(gap: float, plans: str, async_delay: int, seed: int, perception: str, with_disc: bool
           ) -> tuple[list[tuple[float, float]], int | None, float, float]:
    """One drive: the commands (v, omega) of every step, the step whose command is the first
    computed after the appearance (None: never), the footprint's smallest distance to the disc
    [m] from then on, and the control period [s]. Without the disc (the control run) the
    appearance is only marked, at the same moment."""
    scenario = scenario_from_toml(FIELD, "reaction_field")
    world = World(scenario, seed=seed)
    observe = sensors_perception(world, seed) if perception == "sensors" else None
    params = ControllerParams(seed=seed, workspace=(0.0, 0.0, world.width, world.height))
    runner = InlineRunner() if plans == "inline" else DelayedRunner(async_delay)
    ctl = Controller(params, runner=runner)
    goal = Goal(scenario.goal.x, scenario.goal.y, tolerance=scenario.goal.tolerance)
    front = 0.5 * params.robot.length
    disc: ObstacleSet | None = None
    disc_shape = None
    appeared_step = None
    commands: list[tuple[float, float]] = []
    min_clear = math.inf
    while world.time < 60.0:
        if observe is None:
            walls = ideal_obstacles(world)
            seen = walls if disc is None else ObstacleSet.concat([walls, disc])
            obs = Observation(world.time, world.robot_pose, world.encoder_speeds(), seen, goal)
        else:
            perceived = observe(world)
            obs = Observation(world.time, perceived.pose, perceived.wheel_speeds, perceived.obstacles, goal)
        cmd = ctl.step(obs)
        commands.append((cmd.v, cmd.omega))
        world.step(params.control_period, cmd.wheel_speeds)
        pose = world.robot_pose
        v, _ = wheels_to_twist(world.wheel_speeds, params.robot.half_track)
        if appeared_step is None and pose[0] >= 6.0 and v >= 0.97 * params.robot.v_max:
            appeared_step = len(commands)
            ahead = pose[:2] + (front + gap + RADIUS) * np.array([math.cos(pose[2]), math.sin(pose[2])])
            disc_shape = shapely.Point(ahead).buffer(RADIUS, quad_segs=32)
            if with_disc:
                disc = ObstacleSet.circles(ahead[None], RADIUS)
                if observe is not None:
                    world.add_obstacle(CircleSpec(shape="circle", center=(float(ahead[0]), float(ahead[1])),
                                                  radius=RADIUS))
        if disc_shape is not None and appeared_step is not None:
            min_clear = min(min_clear, float(shapely.Polygon(world.footprint()).distance(disc_shape)))
            if len(commands) - appeared_step >= 60:
                break
    return commands, appeared_step, min_clear, params.control_period


def run_case(gap: float, plans: str, async_delay: int, seed: int = 0, perception: str = "ideal") -> dict[str, Any]:
    """The drive with the disc against the same drive without it (same seed, so the same commands
    until the disc appears): the first response is the first command after the appearance that
    is slower (by 0.02 m/s) or turns differently (by 0.05 rad/s) than the control run's at that
    step; in sensors mode the commands of a drive at full speed wander by more than that."""
    cmds, appeared, min_clear, period = _drive(gap, plans, async_delay, seed, perception, with_disc=True)
    control, control_appeared, _, _ = _drive(gap, plans, async_delay, seed, perception, with_disc=False)
    response = None
    matched = appeared is not None and appeared == control_appeared and cmds[:appeared] == control[:appeared]
    if appeared is not None:
        for k in range(appeared, min(len(cmds), len(control))):
            (v, w), (v0, w0) = cmds[k], control[k]
            if v < v0 - 0.02 or abs(w - w0) > 0.05:
                response = k - appeared + 1  # the n-th command computed after the appearance
                break
    return {
        "perception": perception,
        "plans": plans,
        "gap_m": gap,
        "first_response_steps": response,
        "first_response_s": None if response is None else response * period,
        "contact": bool(min_clear <= 0.0),
        "min_clearance_m": min_clear if math.isfinite(min_clear) else None,
        "control_matched": matched,
    }


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("reaction", help="a disc appears ahead of the robot at full speed: first response, contact")
    p.add_argument("--gap", type=float, action="append", help=f"default {GAPS}")
    p.add_argument("--async-delay", type=int, default=3, help="control periods an async plan takes (default 3)")
    p.add_argument("--perception", choices=("ideal", "sensors"), action="append",
                   help="repeatable; default both")
    p.add_argument("--json", metavar="FILE")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    records = [run_case(g, plans, args.async_delay, perception=mode)
               for mode in (args.perception or ["ideal", "sensors"]) for plans in ("inline", "async")
               for g in (args.gap or GAPS)]
    rows = [[r["perception"], r["plans"], f"{r['gap_m']:.1f}", str(r["first_response_steps"]),
             "-" if r["first_response_s"] is None else f"{r['first_response_s']:.1f}", str(r["contact"]),
             f"{r['min_clearance_m']:.3f}"] for r in records]
    print(table(["perception", "plans", "gap [m]", "first response [steps]", "[s]", "contact", "min clearance [m]"], rows))
    print("target: first response <= 2 steps and no contact for every gap >= 0.8 m")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(records, f, indent=1)
    return 0
