"""robotd-bench mpa-budget: the MPA variants compared at equal numbers of fitness evaluations.

Eq 22 as implemented adds an evaluated step in the first third of the iterations (7/3 population
evaluations per iteration instead of 2), and the lean loop evaluates once per iteration; so equal
iterations are not an equal budget. Here each variant gets the same budget of fitness rows and an
iteration count that spends it (its phase schedule scaled to the budget):

    original 2 n per iteration, improved 7/3 n, lean (either variant) n.

Benchmark functions (30-D sphere, Rastrigin, Ackley; several seeds) and the path problem (the
global planner's cold plan on u_trap_deep, env3 and the maze, with the route layer on and off;
collision-free rate, length, iterations to converge). Figures printed and written as JSON, never
asserted.
"""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

import numpy as np

from firmware_sim.world import World
from firmware_sim.world.scenario import load_scenario
from robotd.bench.world_obstacles import ideal_obstacles
from robotd.description import RobotParams
from robotd.planning.global_planner import GlobalPlanner
from robotd.planning.mpa import Variant, minimize
from robotd.planning.params import GlobalPlannerParams

from .functions import FUNCTIONS
from .nav_mpa_study import iterations_to_converge
from .report import table

VARIANTS: dict[str, tuple[Variant, bool, float]] = {  # name: (variant, lean, population evaluations per iteration)
    "original": ("original", False, 2.0),
    "improved (eq 22 added)": ("improved", False, 7.0 / 3.0),
    "original, lean": ("original", True, 1.0),
    "improved, lean (eq 22 alternating)": ("improved", True, 1.0),
}


def iterations_for(budget: int, population: int, per_iteration: float) -> int:
    return max(3, int(budget / (population * per_iteration)))


def functions_study(budget: int, population: int, seeds: int, dim: int) -> list[dict[str, Any]]:
    out = []
    for fname in ("sphere", "rastrigin", "ackley"):
        f, bound = FUNCTIONS[fname]
        for name, (variant, lean, per) in VARIANTS.items():
            it = iterations_for(budget, population, per)
            best, evals = [], []
            for seed in range(seeds):
                res = minimize(f, -bound * np.ones(dim), bound * np.ones(dim), population=population, iterations=it,
                               variant=variant, lean=lean, fads=0.2, rng=np.random.default_rng(seed))
                best.append(float(res.best_f))
                evals.append(res.evaluations)
            out.append({"function": fname, "variant": name, "iterations": it, "evaluations": int(np.mean(evals)),
                        "mean": float(np.mean(best)), "median": float(np.median(best))})
    return out


def path_study(budget: int, seeds: int, scenarios: list[str]) -> list[dict[str, Any]]:
    out = []
    robot = RobotParams()
    for sname in scenarios:
        sc = load_scenario(sname)
        world = World(sc)
        obstacles = ideal_obstacles(world)
        bounds = ((0.0, 0.0), (sc.world.width, sc.world.height))
        for route in (True, False):
            for name, (variant, lean, per) in VARIANTS.items():
                base = GlobalPlannerParams()
                it = iterations_for(budget, base.mpa.population, per)
                prm = base.model_copy(update={"route": route, "restarts": 0, "time_budget": 1e6,
                                              "mpa": base.mpa.model_copy(update={"variant": variant, "lean": lean, "iterations": it})})
                gp = GlobalPlanner(prm, robot)
                ok, lengths, conv, evals = 0, [], [], []
                for seed in range(seeds):
                    plan = gp.plan([sc.start.x, sc.start.y], [sc.goal.x, sc.goal.y], obstacles, bounds, np.random.default_rng(seed))
                    ok += bool(plan.collision_free)
                    if plan.collision_free:
                        lengths.append(plan.length)
                    c = iterations_to_converge(plan.history)
                    if c is not None:
                        conv.append(c * plan.evaluations / max(plan.iterations, 1))
                    evals.append(plan.evaluations)
                out.append({"scenario": sname, "route": route, "variant": name, "iterations": it,
                            "evaluations": int(np.mean(evals)), "collision_free": ok / seeds,
                            "length_m": float(np.mean(lengths)) if lengths else math.nan,
                            "evaluations_to_converge": float(np.median(conv)) if conv else math.nan})
    return out


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("mpa-budget", help="MPA variants at equal numbers of fitness evaluations")
    p.add_argument("--budget", type=int, default=25000, help="fitness rows per run, benchmark functions")
    p.add_argument("--path-budget", type=int, default=5000, help="fitness rows per plan, path problem")
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--path-seeds", type=int, default=5)
    p.add_argument("--scenario", action="append", help="default u_trap_deep, env3, maze")
    p.add_argument("--json", metavar="FILE")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    fr = functions_study(args.budget, 25, args.seeds, 30)
    print(f"benchmark functions, 30-D, population 25, {args.budget} evaluations per run, {args.seeds} seeds, FADs 0.2")
    print(table(["function", "variant", "iterations", "evaluations", "mean best", "median best"],
                [[r["function"], r["variant"], r["iterations"], r["evaluations"], f"{r['mean']:.3g}", f"{r['median']:.3g}"] for r in fr]))
    pr = path_study(args.path_budget, args.path_seeds, args.scenario or ["u_trap_deep", "env3", "maze"])
    print(f"\npath problem: one cold plan, population 50, {args.path_budget} evaluations, {args.path_seeds} seeds")
    print(table(["scenario", "route", "variant", "iterations", "evaluations", "collision-free", "length [m]", "evals to converge"],
                [[r["scenario"], "on" if r["route"] else "off", r["variant"], r["iterations"], r["evaluations"],
                  f"{r['collision_free']:.0%}", f"{r['length_m']:.2f}", f"{r['evaluations_to_converge']:.0f}"] for r in pr]))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"functions": fr, "path": pr}, f, indent=1)
    return 0
