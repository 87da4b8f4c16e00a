"""robotd-bench nav: closed-loop navigation benchmark, scenarios x planners x seeds, in parallel.

    robotd-bench nav --scenario env1 --scenario u_trap --planner dwa-impa --planner classic-dwa \
        --seeds 5 --perception ideal --output bench-out/nav --jobs 2

    robotd-bench nav --config tests/bench/slow-robot.toml --scenario tests/vcan/hil_field.toml \
        --perception sensors --ultrasonic-rate 4      # the robot a configuration describes

Each run drives the World's physics with the Controller (robotd.planning.controller, the project's
only control path) until reached / collision / unreachable / timeout (see nav_episode). Writes
OUT/runs.json (one record per run), OUT/summary.md and OUT/figures/*.png.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
import time
import traceback
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from tqdm import tqdm

from firmware_sim.world import Scenario
from firmware_sim.world.random_field import resolve_scenario
from firmware_sim.world.reference_path import ReferencePath, reference_path
from firmware_sim.world.scenario import ScenarioError
from robotd.service.config import ConfigError, load_config

from . import nav_figures, nav_report, nav_sensors  # noqa: F401  (nav_sensors registers "sensors")
from .nav_episode import PERCEPTION_MODES, PLANNERS, run_episode
from .robot_setup import A02YYUW_RATE_HZ, BenchRobot, SensorSetup, from_daemon_config

DEFAULT_SCENARIOS = ("env1", "env2", "env3")
# The only wall-clock input to the controller's decisions is the global plan's anytime budget.
REPRODUCIBLE: dict[str, Any] = {"global_planner": {"time_budget": 1e6}}


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("nav", help="closed-loop navigation benchmark (scenarios x planners x seeds)")
    p.add_argument(
        "--scenario",
        action="append",
        help="shipped name, TOML path or random:<seed>:<density> (repeatable; default env1, env2, env3)",
    )
    p.add_argument("--planner", action="append", choices=PLANNERS, help="repeatable; default all three")
    p.add_argument("--seeds", type=int, default=3, help="seeds 0..N-1 per scenario and planner (default 3)")
    p.add_argument("--seed-offset", type=int, default=0, help="first seed (default 0)")
    p.add_argument("--perception", default="ideal", help=f"perception mode (known: {', '.join(sorted(PERCEPTION_MODES))})")
    p.add_argument("--config", type=Path, help="a robotd configuration: its resolved [planning] and [perception], "
                   "sensor mounts and camera (on or off) instead of the shipped robot's (the scenario decides the world)")
    p.add_argument("--ultrasonic-rate", type=float, default=A02YYUW_RATE_HZ,
                   help=f"the simulated sonars' frames per second (default {A02YYUW_RATE_HZ:g}, the A02YYUW's)")
    p.add_argument("-o", "--output", "--out", dest="out", type=Path, default=Path("bench-out/nav"),
                   help="output folder (default bench-out/nav; --out: old name)")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="parallel runs (default: the machine's cores)")
    p.add_argument("--no-trajectories", action="store_true", help="leave the trajectory rows out of runs.json")
    p.add_argument("--reproducible", action="store_true",
                   help="global plans stop at their evaluation budget only, not at global_planner.time_budget: "
                   "a seed drives the same way at any load (the daemon keeps its wall-clock budget)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    if args.perception not in PERCEPTION_MODES:
        print(f"robotd-bench nav: unknown perception mode {args.perception!r} (known: {', '.join(sorted(PERCEPTION_MODES))})", file=sys.stderr)
        return 2
    if args.seeds < 1 or args.jobs < 1:
        print("robotd-bench nav: --seeds and --jobs must be >= 1", file=sys.stderr)
        return 2
    if not (math.isfinite(args.ultrasonic_rate) and args.ultrasonic_rate > 0):
        print("robotd-bench nav: --ultrasonic-rate must be a positive number of frames per second", file=sys.stderr)
        return 2
    robot = BenchRobot(sensors=SensorSetup(ultrasonic_rate_hz=args.ultrasonic_rate))
    if args.config is not None:
        try:
            robot = from_daemon_config(load_config(args.config), str(args.config), args.ultrasonic_rate)
        except ConfigError as err:
            print(f"robotd-bench nav: --config {err}", file=sys.stderr)
            return 2
    try:
        scenarios = [resolve_scenario(s) for s in (args.scenario or DEFAULT_SCENARIOS)]
    except ScenarioError as err:
        print(f"robotd-bench nav: {err}", file=sys.stderr)
        return 2
    result = run_benchmark(
        scenarios,
        planners=args.planner or list(PLANNERS),
        seeds=range(args.seed_offset, args.seed_offset + args.seeds),
        perception=args.perception,
        jobs=args.jobs,
        progress=not args.quiet,
        record_trajectory=not args.no_trajectories,
        robot=robot,
        overrides=REPRODUCIBLE if args.reproducible else None,
    )
    written = write_outputs(result, args.out)
    print((args.out / "summary.md").read_text())
    for p in written:
        print(f"wrote {p}")
    return 0


def _task(
    args: tuple[Scenario, str, int, str, ReferencePath | None, dict[str, Any] | None, bool, BenchRobot],
) -> dict[str, Any]:
    scenario, planner, seed, perception, ref, overrides, record, robot = args
    try:
        return run_episode(scenario, planner, seed, perception, ref, overrides, record, robot)
    except Exception as exc:  # one broken run is reported, not fatal to the benchmark
        return {
            "scenario": scenario.name,
            "planner": planner,
            "perception": perception,
            "seed": seed,
            "expect": scenario.expect,
            "status": "error",
            "collision": False,
            "error": f"{type(exc).__name__}: {exc}",
            "traceback": traceback.format_exc(),
        }


def run_benchmark(
    scenarios: Sequence[Scenario],
    planners: Sequence[str],
    seeds: Sequence[int] | range,
    perception: str = "ideal",
    jobs: int = 1,
    progress: bool = True,
    overrides: dict[str, Any] | None = None,
    record_trajectory: bool = True,
    robot: BenchRobot | None = None,
) -> dict[str, Any]:
    """Run every scenario x planner x seed; returns {"meta", "runs", "scenarios", "references"}.

    jobs > 1 runs in a process pool; runs come back sorted by scenario, planner, seed. robot:
    the robot a configuration describes (robot_setup; default the shipped one).
    """
    robot = robot or BenchRobot()
    t0 = time.perf_counter()
    refs = {sc.name: reference_path(sc) for sc in scenarios}
    tasks = [
        (sc, planner, int(seed), perception, refs[sc.name], overrides, record_trajectory, robot)
        for sc in scenarios
        for planner in planners
        for seed in seeds
    ]
    runs: list[dict[str, Any]] = []
    bar = tqdm(total=len(tasks), desc="nav runs", unit="run", disable=not progress, file=sys.stderr)
    if jobs <= 1:
        for t in tasks:
            runs.append(_task(t))
            bar.update()
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futures = [pool.submit(_task, t) for t in tasks]
            for f in as_completed(futures):
                runs.append(f.result())
                bar.update()
    bar.close()
    order = {(sc.name, p, int(s)): i for i, (sc, p, s, *_rest) in enumerate(tasks)}
    runs.sort(key=lambda r: order[(r["scenario"], r["planner"], r["seed"])])
    meta = {
        "scenarios": [sc.name for sc in scenarios],
        "planners": list(planners),
        "seeds": [int(s) for s in seeds],
        "perception": perception,
        "jobs": jobs,
        "overrides": overrides or {},
        "robot": robot.source,
        "ultrasonic_rate_hz": robot.sensors.ultrasonic_rate_hz,
        "wall_s": time.perf_counter() - t0,
        "cpu_count": os.cpu_count(),
    }
    return {"meta": meta, "runs": runs, "scenarios": {sc.name: sc for sc in scenarios}, "references": refs}


def _clean(x: Any) -> Any:
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    return x


def safe_name(name: str) -> str:
    """A scenario name usable in a file name (random:1:2% -> random_1_2pct)."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name.replace("%", "pct"))


def write_outputs(result: dict[str, Any], out: Path) -> list[Path]:
    """runs.json, summary.md and the figures; returns the paths written."""
    out.mkdir(parents=True, exist_ok=True)
    runs = result["runs"]
    written = []
    p = out / "runs.json"
    p.write_text(json.dumps(_clean({"meta": result["meta"], "runs": runs}), allow_nan=False))
    written.append(p)
    p = out / "summary.md"
    p.write_text(nav_report.summary_markdown(runs))
    written.append(p)
    fig_dir = out / "figures"
    ok = [r for r in runs if r["status"] != "error"]
    for name, sc in result["scenarios"].items():
        mine = [r for r in ok if r["scenario"] == name]
        if mine:
            written.append(
                nav_figures.trajectories_figure(sc, mine, result["references"][name], fig_dir / f"trajectories_{safe_name(name)}.png")
            )
    curves = {
        planner: [r["first_plan_history"] for r in ok if r["planner"] == planner and r.get("first_plan_history")]
        for planner in ("dwa-mpa", "dwa-impa")
    }
    conv = nav_figures.convergence_figure(curves, fig_dir / "mpa_convergence.png", "first global plan of each run")
    if conv:
        written.append(conv)
    hist = nav_figures.step_time_figure(ok, fig_dir / "step_time_histogram.png")
    if hist:
        written.append(hist)
    return written
