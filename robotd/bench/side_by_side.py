"""Side-by-side timing of two code trees (this one and a baseline commit) in one run.

    python robotd/bench/side_by_side.py --worker CASE     one measurement with whatever `robotd`
                                                          the interpreter imports (PYTHONPATH picks
                                                          the tree); prints one JSON line
    scripts/bench-baseline [--commit C] [--rounds N]      both trees alternately, N rounds: medians,
                                                          ratios, and this machine's absolute values

Cases: the controller's closed loop on a random field (step times of every step and of the steps
that adopted no plan; wall and thread CPU time: CPU time is less disturbed by a shared machine),
and global plans from the field's start to its goal (time, length, collision-free rate). Only the
controller's public API is used, so older commits run the same code. Printed, never asserted.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

CASES = {
    "field30": {"density": 30 / 9, "size": 30.0},  # ~34 obstacles with the walls: the timing benchmark
    "field300": {"density": 10.0, "size": 55.0},  # ~300 obstacles
}


def _planner_obstacles(world):
    """The world's true obstacles as the planner's ObstacleSet, in either tree (the twin has its own
    primitives since the robot-description change; before it, World returned an ObstacleSet)."""
    try:
        from robotd.bench.world_obstacles import ideal_obstacles
    except ImportError:
        return world.ideal_obstacles()
    return ideal_obstacles(world)


def worker(case: str, steps: int, plans: int, seed: int) -> dict:
    import numpy as np

    from firmware_sim.world.random_field import random_field
    from firmware_sim.world.world import World
    from robotd.planning.controller import Controller
    from robotd.planning.global_planner import GlobalPlanner
    from robotd.planning.params import ControllerParams
    from robotd.planning.types import Goal, Observation

    c = CASES[case]
    sc = random_field(seed, density=c["density"], width=c["size"], height=c["size"])
    world = World(sc, seed=seed)
    params = ControllerParams(planner="dwa-impa", seed=seed, workspace=(0.0, 0.0, world.width, world.height))
    ctl = Controller(params)
    goal = Goal(sc.goal.x, sc.goal.y, tolerance=sc.goal.tolerance)
    wall, cpu, plain_wall, plain_cpu = [], [], [], []
    n_obs = 0
    for _ in range(steps):
        obstacles = _planner_obstacles(world)
        n_obs = len(obstacles)
        obs = Observation(world.time, world.robot_pose, world.encoder_speeds(), obstacles, goal)
        t0, c0 = time.perf_counter(), time.thread_time()
        cmd = ctl.step(obs)
        dw, dc = (time.perf_counter() - t0) * 1e3, (time.thread_time() - c0) * 1e3
        d = cmd.diagnostics
        inline = float(getattr(d, "inline_plan_ms", d.replan_ms if d.replanned else 0.0))
        # an inline plan's share of the CPU time scales like its share of the wall time
        share = inline / dw if dw > 0 else 0.0
        wall.append(max(0.0, dw - inline))
        cpu.append(max(0.0, dc * (1.0 - min(share, 1.0))))
        if not d.replanned:
            plain_wall.append(wall[-1])
            plain_cpu.append(cpu[-1])
        if cmd.status in ("goal_reached", "unreachable") or world.collided:
            break
        for _ in range(10):
            world.step(0.01, cmd.wheel_speeds)
    gp = GlobalPlanner(ctl.global_planner.params, params.robot)
    start = np.array([sc.start.x, sc.start.y])
    static = _planner_obstacles(world)
    plan_wall, plan_cpu, lengths, ok = [], [], [], 0
    for k in range(plans):
        t0, c0 = time.perf_counter(), time.thread_time()
        plan = gp.plan(start, goal.xy, static, ctl.bounds, np.random.default_rng(k))
        plan_wall.append((time.perf_counter() - t0) * 1e3)
        plan_cpu.append((time.thread_time() - c0) * 1e3)
        ok += bool(plan.collision_free)
        if plan.collision_free:
            lengths.append(float(plan.length))

    def pct(xs: list[float], q: float) -> float:
        return float(np.percentile(xs, q)) if xs else float("nan")

    return {
        "case": case,
        "obstacles": n_obs,
        "steps": len(wall),
        "step_wall_p50": pct(wall, 50),
        "step_wall_p99": pct(wall, 99),
        "step_cpu_p50": pct(cpu, 50),
        "step_cpu_p99": pct(cpu, 99),
        "step_cpu_p99_no_plan": pct(plain_cpu, 99),
        "plan_wall_p50": pct(plan_wall, 50),
        "plan_cpu_p50": pct(plan_cpu, 50),
        "plan_length_mean": float(np.mean(lengths)) if lengths else float("nan"),
        "plan_collision_free": ok / max(plans, 1),
        "reached": cmd.status == "goal_reached",
        "sim_time": world.time,
    }


def compare(baseline_tree: str, rounds: int, steps: int, plans: int, commit: str) -> int:
    here = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    trees = {"baseline": baseline_tree, "this": here}
    results: dict[tuple[str, str], list[dict]] = {}
    for r in range(rounds):
        for case in CASES:
            order = ("baseline", "this") if r % 2 == 0 else ("this", "baseline")
            for name in order:
                env = dict(os.environ, PYTHONPATH=trees[name])
                out = subprocess.run(
                    [sys.executable, os.path.abspath(__file__), "--worker", case, "--steps", str(steps), "--plans", str(plans)],
                    env=env, cwd="/tmp", capture_output=True, text=True, check=True,
                )
                results.setdefault((name, case), []).append(json.loads(out.stdout.strip().splitlines()[-1]))
                print(f"round {r + 1}/{rounds} {case} {name} done", file=sys.stderr)
    keys = ["step_cpu_p50", "step_cpu_p99", "step_cpu_p99_no_plan", "step_wall_p50", "step_wall_p99",
            "plan_cpu_p50", "plan_wall_p50", "plan_length_mean", "plan_collision_free"]
    print(f"baseline {commit} vs this tree; {rounds} alternating rounds; medians over rounds; load {os.getloadavg()[0]:.1f}")
    for case in CASES:
        b, t = results[("baseline", case)], results[("this", case)]
        print(f"\n{case}: {t[0]['obstacles']} obstacles, {t[0]['steps']} steps (baseline {b[0]['steps']})")
        print(f"  {'figure':24s} {'baseline':>10s} {'this':>10s} {'ratio':>7s}")
        for k in keys:
            mb = statistics.median(x[k] for x in b)
            mt = statistics.median(x[k] for x in t)
            ratio = mt / mb if mb else float("nan")
            print(f"  {k:24s} {mb:10.3f} {mt:10.3f} {ratio:7.3f}")
    b30 = statistics.median(x["step_cpu_p99"] for x in results[("baseline", "field30")])
    t300 = statistics.median(x["step_cpu_p99"] for x in results[("this", "field300")])
    t30 = statistics.median(x["step_cpu_p99"] for x in results[("this", "field30")])
    n30 = results[("this", "field30")][0]["obstacles"]
    n300 = results[("this", "field300")][0]["obstacles"]
    print(f"\n300-obstacle step p99 (CPU) {t300:.2f} ms vs baseline 30-obstacle p99 {b30:.2f} ms; "
          f"growth {(t300 - t30) / max(n300 - n30, 1) * 1e3:.1f} us per obstacle (this tree)")
    return 0


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--worker", choices=sorted(CASES))
    ap.add_argument("--baseline-tree")
    ap.add_argument("--commit", default="239b1bc")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--plans", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    if a.worker:
        print(json.dumps(worker(a.worker, a.steps, a.plans, a.seed)))
        return 0
    if not a.baseline_tree:
        ap.error("--baseline-tree or --worker")
    return compare(a.baseline_tree, a.rounds, a.steps, a.plans, a.commit)


if __name__ == "__main__":
    sys.exit(main())
