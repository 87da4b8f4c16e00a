"""robotd-bench timing: the controller step with ~30 obstacles, the QP solve and a global plan on a
30 m x 30 m field. Wall-clock figures of this machine, printed, never asserted."""

from __future__ import annotations

import argparse
import time

import numpy as np

from firmware_sim.world.random_field import random_field
from firmware_sim.world.world import World
from robotd.planning.controller import Controller
from robotd.planning.global_planner import GlobalPlanner
from robotd.planning.obstacles import near
from robotd.planning.params import ControllerParams
from robotd.planning.types import Goal, Observation

from .report import table, write_json
from .world_obstacles import ideal_obstacles


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("timing", help="step, QP and global-plan wall times")
    p.add_argument("--planner", choices=["classic-dwa", "dwa-mpa", "dwa-impa"], default="dwa-impa")
    p.add_argument("--steps", type=int, default=600, help="control steps of the closed loop (10 Hz)")
    p.add_argument("--plans", type=int, default=10, help="global plans to time")
    p.add_argument("--density", type=float, default=30 / 9, help="obstacles per 100 m^2 (30 on 30 m x 30 m)")
    p.add_argument("--size", type=float, default=30.0, help="side of the square field [m] (40 m at density 19: ~300 obstacles)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", metavar="FILE")
    p.set_defaults(func=run)


def benchmark(planner: str, steps: int, plans: int, density: float, seed: int, size: float = 30.0) -> dict:
    scenario = random_field(seed, density=density, width=size, height=size)
    world = World(scenario, seed=seed)
    params = ControllerParams(planner=planner, seed=seed, workspace=(0.0, 0.0, world.width, world.height))
    ctl = Controller(params)
    goal = Goal(scenario.goal.x, scenario.goal.y, tolerance=scenario.goal.tolerance)
    step_ms, qp_ms, replan_ms, n_obstacles = [], [], [], []
    adopting: list[bool] = []
    qp_cases = []
    for _ in range(steps):
        obstacles = ideal_obstacles(world)
        n_obstacles.append(len(obstacles))
        obs = Observation(world.time, world.robot_pose, world.encoder_speeds(), obstacles, goal)
        u_prev = ctl.u_prev.copy()
        cmd = ctl.step(obs)
        step_ms.append(cmd.diagnostics.step_ms)
        adopting.append(cmd.diagnostics.adopted_plan)
        if cmd.diagnostics.replanned:
            replan_ms.append(cmd.diagnostics.replan_ms)
        if cmd.diagnostics.qp_status != "not run":
            qp_cases.append((obs.pose, np.array(cmd.diagnostics.reference), u_prev, obstacles))
        if cmd.status in ("goal_reached", "unreachable") or world.collided:
            break
        for _ in range(10):
            world.step(0.01, cmd.wheel_speeds)
    # the QP alone, on the states the loop met
    robot = params.robot
    reach = robot.circumscribed_radius + robot.v_max + 1.0
    for pose, u_ref, u_prev, obstacles in qp_cases:
        local = near(obstacles, pose, reach).inflated(robot.inflation)
        t0 = time.perf_counter()
        ctl.safety.filter(pose, u_ref, u_prev, local)
        qp_ms.append((time.perf_counter() - t0) * 1e3)
    gp = GlobalPlanner(ctl.global_planner.params, robot)
    static = ideal_obstacles(world)
    start = np.array([scenario.start.x, scenario.start.y])
    plan_ms, plan_ok = [], 0
    for k in range(plans):
        plan = gp.plan(start, goal.xy, static, ctl.bounds, np.random.default_rng(k))
        plan_ms.append(plan.wall_s * 1e3)
        plan_ok += plan.collision_free
    pct = lambda xs, q: float(np.percentile(xs, q)) if len(xs) else float("nan")  # noqa: E731
    plain = [t for t, a in zip(step_ms, adopting, strict=True) if not a]
    return {
        "planner": planner,
        "scenario": scenario.name,
        "obstacles": int(np.median(n_obstacles)) if n_obstacles else 0,
        "steps": len(step_ms),
        "step_ms_p50": pct(step_ms, 50),
        "step_ms_p99": pct(step_ms, 99),
        "step_ms_max": pct(step_ms, 100),
        "step_ms_p99_without_adoption": pct(plain, 99),
        "adopting_steps": len(step_ms) - len(plain),
        "qp_ms_p50": pct(qp_ms, 50),
        "qp_ms_p99": pct(qp_ms, 99),
        "global_plan_ms": pct(plan_ms, 50),
        "global_plan_ms_p90": pct(plan_ms, 90),
        "global_plan_collision_free": f"{plan_ok}/{plans}",
        "inline_replans": len(replan_ms),
        "targets": {"step_ms_p99": 10.0, "qp_ms_p99": 1.5, "global_plan_ms": 100.0},
    }


def run(args: argparse.Namespace) -> int:
    r = benchmark(args.planner, args.steps, args.plans, args.density, args.seed, args.size)
    rows = [
        ["controller step p50 / p99 [ms]", f"{r['step_ms_p50']:.2f} / {r['step_ms_p99']:.2f}", "p99 <= 10"],
        [f"step p99 without the {r['adopting_steps']} plan-adopting steps [ms]", f"{r['step_ms_p99_without_adoption']:.2f}", ""],
        ["QP (safety filter) p50 / p99 [ms]", f"{r['qp_ms_p50']:.3f} / {r['qp_ms_p99']:.3f}", "p99 <= 1.5"],
        ["global plan median / p90 [ms]", f"{r['global_plan_ms']:.1f} / {r['global_plan_ms_p90']:.1f}", "<= 100"],
    ]
    print(f"{r['scenario']}: {r['obstacles']} obstacles (walls included), planner {r['planner']}, {r['steps']} steps")
    print(table(["what", "measured", "target"], rows))
    print(f"global plans collision-free: {r['global_plan_collision_free']}")
    if args.json:
        write_json(args.json, r)
    return 0
