"""robotd-bench ablation: the local MPA refinement on and off (and in its variants), same
scenarios and seeds: what it buys in time to goal, smoothness, clearance and control error, and
what it costs per control step. Figures printed, never asserted."""

from __future__ import annotations

import argparse
import json
from typing import Any

import numpy as np

from firmware_sim.world.reference_path import reference_path
from firmware_sim.world.scenario import load_scenario

from .nav_episode import run_episode
from .report import table

VARIANTS: dict[str, dict[str, Any]] = {
    "off": {"local": {"refine": False}},
    "receding": {"local": {"refine": True, "receding": True}},
    "per step, lean, 2 iterations": {"local": {"refine": True, "receding": False, "lean": True, "mpa": {"iterations": 2}}},
    "per step, lean, 3 iterations (default)": {"local": {"refine": True, "receding": False, "lean": True}},
    "per step, lean, 4 iterations": {"local": {"refine": True, "receding": False, "lean": True, "mpa": {"iterations": 4}}},
    "per step, reference loop": {"local": {"refine": True, "receding": False, "lean": False}},
}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("ablation", help="the local MPA refinement on/off: what it buys per millisecond")
    p.add_argument("--scenario", action="append", help="shipped name or TOML path (default env1, env2, env3)")
    p.add_argument("--seeds", type=int, default=2)
    p.add_argument("--variant", action="append", choices=sorted(VARIANTS), help="default: all")
    p.add_argument("--json", metavar="FILE")
    p.set_defaults(func=run)


def _mean(runs: list[dict[str, Any]], key: str) -> float:
    xs = [r[key] for r in runs if r.get(key) is not None]
    return float(np.mean(xs)) if xs else float("nan")


def run(args: argparse.Namespace) -> int:
    scenarios = [load_scenario(s) for s in (args.scenario or ["env1", "env2", "env3"])]
    refs = {sc.name: reference_path(sc) for sc in scenarios}
    variants = args.variant or list(VARIANTS)
    out: dict[str, list[dict[str, Any]]] = {}
    for name in variants:
        runs = []
        for sc in scenarios:
            for seed in range(args.seeds):
                r = run_episode(sc, "dwa-impa", seed, "ideal", refs[sc.name], VARIANTS[name], record_trajectory=False)
                r.pop("step_ms", None)
                r.pop("path_error_m", None)
                r.pop("global_path", None)
                runs.append(r)
        out[name] = runs
    rows = []
    for name, runs in out.items():
        reached = sum(r["status"] == "reached" for r in runs)
        rows.append([
            name,
            f"{reached}/{len(runs)}",
            f"{sum(bool(r['collision']) for r in runs)}",
            f"{_mean(runs, 'time_to_goal_s'):.2f}",
            f"{_mean(runs, 'smoothness_rad_per_m'):.4f}",
            f"{_mean(runs, 'min_clearance_m'):.3f}",
            f"{_mean(runs, 'control_error_m'):.4f}",
            f"{_mean(runs, 'step_ms_p50'):.2f} / {_mean(runs, 'step_ms_p99'):.2f}",
        ])
    print(f"scenarios {', '.join(sc.name for sc in scenarios)}; seeds 0..{args.seeds - 1}; planner dwa-impa, perception ideal")
    print(table(["refinement", "reached", "collisions", "time to goal [s]", "smoothness [rad/m]", "min clearance [m]",
                 "control error RMS [m]", "step p50 / p99 [ms]"], rows))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1, default=str)
    return 0
