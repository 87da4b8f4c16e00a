"""The improved-vs-original MPA study on the global planner (the paper's section 4.3 claims).

For each variant and seed, the project's GlobalPlanner plans once from the scenario's start to its
goal among World.ideal_obstacles() (the same obstacles, walls included, the controller is given),
cold (no warm start), with no restarts and an unlimited wall-clock budget, so every run does the
full iteration count whatever the machine's load. Measured per run:

- collision_free: the plan clears every obstacle inflated by the robot radius. On the U-trap this is
  the "escape" (a path around the trap instead of into its pocket).
- iterations_to_converge: the first iteration whose best fitness is within 1 % of the run's final
  best fitness.
- length of the path [m] and the wall time [s] of the plan.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

from firmware_sim.world import Scenario, World
from robotd.description import RobotParams
from robotd.planning.global_planner import GlobalPlanner
from robotd.planning.params import GlobalPlannerParams

from .world_obstacles import ideal_obstacles

CONVERGED_WITHIN = 0.01  # relative to the final best fitness

UNLIMITED_BUDGET = 1e6  # [s]


def iterations_to_converge(history: Sequence[float], within: float = CONVERGED_WITHIN) -> int | None:
    """First 1-based iteration whose best fitness is within `within` (relative) of the final one."""
    h = np.asarray(history, dtype=float)
    if h.size == 0 or not np.isfinite(h[-1]):
        return None
    ok = np.flatnonzero(h <= h[-1] + within * abs(h[-1]))
    return int(ok[0]) + 1


def study_params(variant: str, iterations: int | None = None) -> GlobalPlannerParams:
    """The controller's global-planner settings, one cold MPA run of `variant`, no wall-clock limit."""
    base = GlobalPlannerParams().model_dump()
    base["mpa"].update(variant=variant, **({"iterations": iterations} if iterations else {}))
    base.update(restarts=0, time_budget=UNLIMITED_BUDGET)
    return GlobalPlannerParams.model_validate(base)


def plan_once(scenario: Scenario, variant: str, seed: int, iterations: int | None = None) -> dict[str, Any]:
    """One cold global plan; returns a JSON-ready record."""
    world = World(scenario)
    params = study_params(variant, iterations)
    planner = GlobalPlanner(params, RobotParams())
    bounds = ((0.0, 0.0), (scenario.world.width, scenario.world.height))
    start = np.array([scenario.start.x, scenario.start.y])
    goal = np.array([scenario.goal.x, scenario.goal.y])
    t0 = time.perf_counter()
    plan = planner.plan(start, goal, ideal_obstacles(world), bounds, np.random.default_rng(seed), warm_start=None)
    return {
        "scenario": scenario.name,
        "variant": variant,
        "seed": seed,
        "iterations": plan.iterations,
        "population": params.mpa.population,
        "collision_free": bool(plan.collision_free),
        "length_m": float(plan.length),
        "fitness": float(plan.fitness),
        "iterations_to_converge": iterations_to_converge(plan.history),
        "history": [float(x) for x in plan.history],
        "wall_s": time.perf_counter() - t0,
        "evaluations": plan.evaluations,
    }


def _plan_task(args: tuple[Scenario, str, int, int | None]) -> dict[str, Any]:
    return plan_once(*args)


def run_study(
    scenarios: Sequence[Scenario],
    seeds: Sequence[int] | range,
    variants: Sequence[str] = ("original", "improved"),
    iterations: int | None = None,
    jobs: int = 1,
) -> list[dict[str, Any]]:
    """plan_once for every scenario x variant x seed (in a process pool when jobs > 1)."""
    tasks = [(sc, v, int(s), iterations) for sc in scenarios for v in variants for s in seeds]
    if jobs <= 1:
        return [_plan_task(t) for t in tasks]
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        return list(pool.map(_plan_task, tasks))


def summarise(records: Sequence[dict[str, Any]]) -> dict[tuple[str, str], dict[str, Any]]:
    """Per (scenario, variant): runs, success rate, iterations to converge, mean path length, wall time."""
    out: dict[tuple[str, str], dict[str, Any]] = {}
    keys = sorted({(r["scenario"], r["variant"]) for r in records})
    for key in keys:
        rs = [r for r in records if (r["scenario"], r["variant"]) == key]
        ok = [r for r in rs if r["collision_free"]]
        conv = [r["iterations_to_converge"] for r in rs if r["iterations_to_converge"] is not None]
        conv_ok = [r["iterations_to_converge"] for r in ok if r["iterations_to_converge"] is not None]
        out[key] = {
            "runs": len(rs),
            "collision_free": len(ok),
            "success_rate": len(ok) / len(rs) if rs else float("nan"),
            "iterations": rs[0]["iterations"] if rs else 0,
            "conv_mean": float(np.mean(conv)) if conv else float("nan"),
            "conv_std": float(np.std(conv, ddof=1)) if len(conv) > 1 else float("nan"),
            "conv_ok_mean": float(np.mean(conv_ok)) if conv_ok else float("nan"),
            "length_mean": float(np.mean([r["length_m"] for r in ok])) if ok else float("nan"),
            "length_std": float(np.std([r["length_m"] for r in ok], ddof=1)) if len(ok) > 1 else float("nan"),
            "wall_mean": float(np.mean([r["wall_s"] for r in rs])) if rs else float("nan"),
        }
    return out
