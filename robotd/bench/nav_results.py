"""Regenerate docs/results.md: the paper's experiments redone, the MPA study, our targets.

    scripts/results                 # the documented command (the default run; see docs/simulator.md)
    python -m robotd.bench.nav_results --quick --docs /tmp/docs   # a smoke run in a minute or two

Parts (each figure as measured, misses included):
  A. closed loop, every planner, on env1-3 (paper tables 2 and 3, figures 6 and 7) and on the other
     scenarios (U-traps, narrow passage, moving obstacles, unreachable goal, random fields);
  B. paper table 2 redone: response time of one global plan vs the MPA iteration count;
  C. paper table 3 redone: closed-loop smoothness vs the MPA iteration count (dwa-impa);
  D. improved vs original MPA: iterations to converge, U-trap escape rate, mean path length.
Raw records go to --raw (default bench-out/results), the document and its figures to --docs.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from firmware_sim.world import load_scenario
from firmware_sim.world.random_field import random_field, resolve_scenario
from firmware_sim.world.reference_path import reference_path
from robotd.planning.params import GlobalPlannerParams

from . import nav_figures, nav_report, perception_accuracy
from .nav import _clean, run_benchmark, safe_name
from .nav_episode import PLANNERS
from .nav_mpa_study import plan_once, run_study, summarise
from .nav_report import markdown_table, mean_std

PAPER_ENVS = ("env1", "env2", "env3")
OTHER_SCENARIOS = ("u_trap", "u_trap_deep", "narrow_passage", "moving_crossing", "unreachable")
MUST_SUCCEED = ("env1", "env2", "env3", "u_trap", "narrow_passage")
# issue 9: buildings (dwa-impa only: the other planners time out in them, which costs minutes and says nothing new)
STRUCTURED = ("maze", "rooms", "spiral", "dead_end", "warehouse", "fast_crossers", "maze_sealed")
STRUCTURED_SENSORS = ("rooms", "dead_end", "warehouse")
PAPER_TABLE2_METHOD = {10: 1.2, 20: 1.0, 30: 1.3, 40: 1.5, 50: 1.1, 60: 1.2, 70: 1.1, 80: 1.2, 90: 1.3, 100: 1.5}
PAPER_TABLE3_METHOD = {
    10: "0.87 ± 0.12", 20: "0.82 ± 0.10", 30: "0.91 ± 0.14", 40: "0.95 ± 0.15", 50: "0.88 ± 0.11",
    60: "0.93 ± 0.13", 70: "0.89 ± 0.12", 80: "0.84 ± 0.10", 90: "0.92 ± 0.14", 100: "0.86 ± 0.11",
}


@dataclass
class Plan:
    """How much to run. The defaults are the documented run of scripts/results."""

    seeds: int = 3
    random_fields: int = 10
    random_density: float = 3.0
    mpa_runs: int = 50
    table2_iterations: Sequence[int] = tuple(range(10, 101, 10))
    table2_seeds: int = 5
    table3_iterations: Sequence[int] = (10, 20, 40, 60, 80, 100)
    table3_seeds: int = 1
    jobs: int = field(default_factory=lambda: os.cpu_count() or 1)
    scenarios: Sequence[str] = PAPER_ENVS + OTHER_SCENARIOS
    sensor_scenarios: Sequence[str] = (*PAPER_ENVS, "moving_crossing")
    sensor_seeds: int = 2
    accuracy_seeds: int = 2
    structured: Sequence[str] = STRUCTURED
    structured_sensors: Sequence[str] = STRUCTURED_SENSORS
    structured_seeds: int = 2

    @staticmethod
    def quick(jobs: int) -> Plan:
        return Plan(
            seeds=1, random_fields=1, mpa_runs=4, table2_iterations=(10, 60), table2_seeds=1,
            table3_iterations=(20,), table3_seeds=1, jobs=jobs, scenarios=("env1", "u_trap", "unreachable"),
            sensor_scenarios=("env1",), sensor_seeds=1, accuracy_seeds=1,
            structured=("dead_end", "maze_sealed"), structured_sensors=("dead_end",), structured_seeds=1,
        )

    @staticmethod
    def reduced(jobs: int) -> Plan:
        """Every section, fewer seeds and sweeps (a shared, loaded machine)."""
        return Plan(
            seeds=1, random_fields=3, mpa_runs=10, table2_iterations=(10, 50, 100), table2_seeds=2,
            table3_iterations=(20, 60), table3_seeds=1, jobs=jobs, sensor_seeds=1, accuracy_seeds=1, structured_seeds=1,
        )


# ---------------------------------------------------------------------------------------------- runs
def run_all(plan: Plan, progress: bool = True) -> dict[str, Any]:
    t0 = time.perf_counter()
    load_start = os.getloadavg()
    commit = _git_commit()  # the code that runs is the code at the start
    scenarios = [load_scenario(n) for n in plan.scenarios]
    scenarios += [random_field(1000 + i, density=plan.random_density) for i in range(plan.random_fields)]
    main = run_benchmark(scenarios, PLANNERS, range(plan.seeds), jobs=plan.jobs, progress=progress)
    t_main = time.perf_counter() - t0

    env3 = load_scenario("env3")
    t1 = time.perf_counter()
    table2 = [
        plan_once(env3, "improved", seed, iterations=it) for it in plan.table2_iterations for seed in range(plan.table2_seeds)
    ]
    t_table2 = time.perf_counter() - t1

    t2 = time.perf_counter()
    table3: dict[int, list[dict[str, Any]]] = {}
    envs = [load_scenario(n) for n in PAPER_ENVS if n in plan.scenarios] or [load_scenario("env1")]
    for it in plan.table3_iterations:
        res = run_benchmark(
            envs, ["dwa-impa"], range(plan.table3_seeds), jobs=plan.jobs, progress=progress,
            overrides={"global_planner": {"mpa": {"iterations": int(it)}}}, record_trajectory=False,
        )
        table3[int(it)] = res["runs"]
    t_table3 = time.perf_counter() - t2

    t3 = time.perf_counter()
    study_scenarios = [load_scenario(n) for n in ("u_trap", "u_trap_deep", "env3")]
    study = run_study(study_scenarios, range(plan.mpa_runs), jobs=plan.jobs)
    t_study = time.perf_counter() - t3

    t4 = time.perf_counter()
    sensors = run_benchmark(
        [load_scenario(n) for n in plan.sensor_scenarios], ["dwa-impa"], range(plan.sensor_seeds),
        perception="sensors", jobs=plan.jobs, progress=progress, record_trajectory=False,
    )
    accuracy = perception_accuracy.summarise(perception_accuracy.run(shapes=("circle",), seeds=plan.accuracy_seeds))
    t_sensors = time.perf_counter() - t4

    t5 = time.perf_counter()
    structured_scenarios = [load_scenario(n) for n in plan.structured]
    structured = run_benchmark(structured_scenarios, ["dwa-impa"], range(plan.structured_seeds), jobs=plan.jobs,
                               progress=progress, record_trajectory=False)["runs"]
    structured_sensors = run_benchmark(
        [load_scenario(n) for n in plan.structured_sensors], ["dwa-impa"], range(plan.structured_seeds),
        perception="sensors", jobs=plan.jobs, progress=progress, record_trajectory=False,
    )["runs"]
    t_structured = time.perf_counter() - t5
    return {
        "main": main,
        "table2": table2,
        "table3": table3,
        "study": study,
        "sensors": sensors["runs"],
        "accuracy": accuracy,
        "structured": structured,
        "structured_sensors": structured_sensors,
        "walls": {"closed loop": t_main, "table 2": t_table2, "table 3": t_table3, "MPA study": t_study,
                  "sensors": t_sensors, "structured worlds": t_structured, "total": time.perf_counter() - t0},
        "load": {"start": list(load_start), "end": list(os.getloadavg())},
        "plan": asdict(plan),
        "commit": commit,
        "date": time.strftime("%Y-%m-%d"),
    }


def to_raw(result: dict[str, Any]) -> dict[str, Any]:
    """The JSON-ready form of run_all's result (what --raw stores and --from-raw reads)."""
    raw = {k: v for k, v in result.items() if k != "main"}
    raw["main"] = {"meta": result["main"]["meta"], "runs": result["main"]["runs"]}
    raw["table3"] = {str(k): v for k, v in result["table3"].items()}
    return _clean(raw)


def from_raw(raw: dict[str, Any]) -> dict[str, Any]:
    """Rebuild run_all's result from its raw form: scenarios and reference paths are recomputed."""
    result = dict(raw)
    scenarios = {name: resolve_scenario(name) for name in raw["main"]["meta"]["scenarios"]}
    result["main"] = dict(raw["main"], scenarios=scenarios, references={n: reference_path(sc) for n, sc in scenarios.items()})
    result["table3"] = {int(k): v for k, v in raw["table3"].items()}
    return result


# ---------------------------------------------------------------------------------------------- helpers
def _fmt(x: float | None, digits: int = 2) -> str:
    return "—" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def _vals(runs: Sequence[dict[str, Any]], key: str) -> np.ndarray:
    return np.asarray([r[key] for r in runs if r.get(key) is not None and math.isfinite(r[key])], dtype=float)


def _git_commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=10)
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _met(ok: bool) -> str:
    return "met" if ok else "**missed**"


# ---------------------------------------------------------------------------------------------- document
def targets_section(runs: Sequence[dict[str, Any]]) -> str:
    ours = [r for r in runs if r["planner"] == "dwa-impa" and r["status"] != "error"]
    rows = []
    coll = [r for r in runs if r["collision"]]
    coll_ours = [r for r in ours if r["collision"]]
    rows.append(["zero collisions in every run (dwa-impa)", f"{len(coll_ours)} collisions in {len(ours)} runs", _met(not coll_ours)])
    rows.append(["(all planners, for comparison)", f"{len(coll)} collisions in {len(runs)} runs", "—"])
    for name in MUST_SUCCEED:
        rs = [r for r in ours if r["scenario"] == name]
        if rs:
            n = sum(r["status"] == "reached" for r in rs)
            rows.append([f"success 100 % on {name}", f"{n}/{len(rs)}", _met(n == len(rs))])
    rnd = [r for r in ours if r["scenario"].startswith("random:")]
    if rnd:
        n = sum(r["status"] == "reached" for r in rnd)
        rows.append([">= 95 % success on random fields", f"{n}/{len(rnd)} ({100 * n / len(rnd):.0f} %)", _met(n >= 0.95 * len(rnd))])
    reached = [r for r in ours if r["status"] == "reached" and r.get("path_ratio") is not None]
    if reached:
        worst = max(reached, key=lambda r: r["path_ratio"])
        over = [r for r in reached if r["path_ratio"] > 1.10]
        rows.append(["path length <= 1.10 x reference", f"max {worst['path_ratio']:.3f} ({worst['scenario']}), {len(over)} runs above",
                     _met(not over)])
        sm = _vals(reached, "smoothness_rad_per_m")
        rows.append(["smoothness <= 0.5 rad/m", f"mean {sm.mean():.3f}, max {sm.max():.3f}", _met(bool(sm.max() <= 0.5))])
    ce = _vals([r for r in ours if r["expect"] == "reachable"], "control_error_m")
    if ce.size:
        rows.append(["control error < 0.05 m", f"mean {ce.mean():.3f}, max {ce.max():.3f}", _met(bool(ce.max() < 0.05))])
    un = [r for r in runs if r["scenario"] == "unreachable" and r["status"] != "error"]
    if un:
        bad = [r for r in un if r["status"] not in ("unreachable", "timeout")]
        spin = max((r.get("turn_in_place_rad") or 0.0) for r in un)
        by = ", ".join(f"{p}: " + "/".join(sorted({r['status'] for r in un if r['planner'] == p})) for p in PLANNERS)
        rows.append(["unreachable goal: timeout or unreachable, no collision", by, _met(not bad)])
        rows.append(["... and no endless spinning", f"largest turn on the spot {spin:.1f} rad", _met(spin < 4 * math.pi)])
    return markdown_table(["target", "measured", ""], rows)


def collisions_section(runs: Sequence[dict[str, Any]]) -> str:
    """Every collision: where, when, and how fast the robot was moving at contact."""
    rows = []
    for r in runs:
        if not r["collision"]:
            continue
        last = r["trajectory"][-1] if r.get("trajectory") else [None] * 6
        speed = "—" if last[4] is None else f"{last[4]:.2f}"
        where = "—" if last[1] is None else f"({last[1]:.2f}, {last[2]:.2f})"
        rows.append([r["scenario"], r["planner"], str(r["seed"]), _fmt(r.get("collision_time_s"), 2), where, speed])
    if not rows:
        return "No collisions."
    return markdown_table(["scenario", "planner", "seed", "contact at [s]", "robot at [m]", "robot speed [m/s] (end of that control period)"], rows)


def paper_section(runs: Sequence[dict[str, Any]]) -> str:
    rows = []
    for env in PAPER_ENVS:
        for planner in PLANNERS:
            rs = [r for r in runs if r["scenario"] == env and r["planner"] == planner and r["status"] != "error"]
            if not rs:
                continue
            reached = [r for r in rs if r["status"] == "reached"]
            rows.append([
                env, planner,
                f"{sum(not r['collision'] for r in rs)}/{len(rs)}",
                f"{len(reached)}/{len(rs)}",
                mean_std(rs, "control_error_m", 3),
                mean_std(rs, "step_ms_p50", 1),
                mean_std(rs, "step_ms_p99", 1),
                mean_std(rs, "replan_ms_p50", 0),
                mean_std(reached, "smoothness_rad_per_m", 3),
                mean_std(reached, "path_ratio", 3),
            ])
    return markdown_table(
        ["env", "planner", "collision-free", "reached", "control error [m]", "step p50 [ms]", "step p99 [ms]",
         "global plan p50 [ms]", "smoothness [rad/m]", "path / reference"],
        rows,
    )


def table2_section(records: Sequence[dict[str, Any]]) -> str:
    rows = []
    for it in sorted({r["iterations"] for r in records}):
        rs = [r for r in records if r["iterations"] == it]
        wall = np.array([r["wall_s"] for r in rs])
        ok = sum(r["collision_free"] for r in rs)
        rows.append([str(it), f"{wall.mean():.3f}" + (f" ± {wall.std(ddof=1):.3f}" if len(wall) > 1 else ""),
                     f"{ok}/{len(rs)}", f"{np.mean([r['length_m'] for r in rs]):.2f}",
                     _fmt(PAPER_TABLE2_METHOD.get(it), 1)])
    return markdown_table(["MPA iterations", "one global plan [s]", "collision-free", "path [m]", "paper, method [s]"], rows)


def table3_section(table3: dict[int, list[dict[str, Any]]]) -> str:
    rows = []
    for it, runs in sorted(table3.items()):
        ok = [r for r in runs if r["status"] == "reached"]
        rows.append([str(it), f"{len(ok)}/{len(runs)}", mean_std(ok, "smoothness_rad_per_m", 3),
                     mean_std(ok, "path_ratio", 3), mean_std(runs, "control_error_m", 3), PAPER_TABLE3_METHOD.get(it, "—")])
    return markdown_table(["MPA iterations", "reached (env1-3)", "smoothness [rad/m]", "path / reference",
                           "control error [m]", "paper, method [rad/m]"], rows)


def study_section(records: Sequence[dict[str, Any]]) -> str:
    s = summarise(records)
    rows = []
    for name in ("env3", "u_trap", "u_trap_deep"):
        o, i = s.get((name, "original")), s.get((name, "improved"))
        if not o or not i:
            continue
        shorter = 100.0 * (1.0 - i["length_mean"] / o["length_mean"]) if o["length_mean"] > 0 else float("nan")
        rows.append([name, f"{o['runs']} + {i['runs']}",
                     f"{_fmt(o['conv_mean'], 1)} ± {_fmt(o['conv_std'], 1)}", f"{_fmt(i['conv_mean'], 1)} ± {_fmt(i['conv_std'], 1)}",
                     f"{100 * o['success_rate']:.0f} %", f"{100 * i['success_rate']:.0f} %",
                     f"{_fmt(o['length_mean'])}", f"{_fmt(i['length_mean'])}", f"{_fmt(shorter, 1)} %",
                     f"{_fmt(o['wall_mean'], 2)} / {_fmt(i['wall_mean'], 2)}"])
    return markdown_table(
        ["scenario", "runs (orig + impr)", "iterations to converge, original", "improved", "collision-free, original",
         "improved", "mean path, original [m]", "improved [m]", "improved shorter by", "wall per plan [s] (o / i)"],
        rows,
    )


def other_section(runs: Sequence[dict[str, Any]]) -> str:
    others = [r for r in runs if r["scenario"] not in PAPER_ENVS]
    rnd = [dict(r, scenario=f"random fields (density {r['scenario'].split(':')[2]})") if r["scenario"].startswith("random:") else r
           for r in others]
    return markdown_table(nav_report.SUMMARY_COLUMNS, nav_report.summary_rows(rnd))


def sensors_section(sensor_runs: Sequence[dict[str, Any]], ideal_runs: Sequence[dict[str, Any]]) -> str:
    """Closed loop with the simulated sensors next to the same scenarios with ideal perception."""
    rows = []
    for name in sorted({r["scenario"] for r in sensor_runs}):
        for mode, pool in (("sensors", sensor_runs), ("ideal", ideal_runs)):
            rs = [r for r in pool if r["scenario"] == name and r["planner"] == "dwa-impa" and r["status"] != "error"]
            if not rs:
                continue
            reached = [r for r in rs if r["status"] == "reached"]
            statuses = ", ".join(f"{k} {v}" for k, v in sorted(Counter(r["status"] for r in rs).items()))
            clear = _vals(rs, "min_clearance_m")
            rows.append([
                name, mode, f"{len(reached)}/{len(rs)}", str(sum(r["collision"] for r in rs)), statuses,
                mean_std(reached, "time_to_goal_s", 1), mean_std(reached, "path_length_m"),
                _fmt(float(clear.min()) if clear.size else None, 3), mean_std(rs, "step_ms_p50", 1),
            ])
    return markdown_table(
        ["scenario", "perception", "reached", "collisions", "outcomes", "time to goal [s]", "path [m]",
         "min clearance [m]", "step p50 [ms]"], rows)


def structured_section(ideal: Sequence[dict[str, Any]], sensors: Sequence[dict[str, Any]]) -> str:
    """Buildings (issue 9): every reachable one reached, no collision, path <= 1.05 x the reference
    (1.10 with sensors), the sealed goal reported unreachable within 1 s without driving."""
    rows, target_rows = [], []
    for mode, pool in (("ideal", ideal), ("sensors", sensors)):
        limit = 1.05 if mode == "ideal" else 1.10
        for name in sorted({r["scenario"] for r in pool}):
            rs = [r for r in pool if r["scenario"] == name and r["status"] != "error"]
            errors = [r for r in pool if r["scenario"] == name and r["status"] == "error"]
            reached = [r for r in rs if r["status"] == "reached"]
            statuses = ", ".join(f"{k} {v}" for k, v in sorted(Counter(r["status"] for r in rs + errors).items()))
            ratios = [r["path_ratio"] for r in reached if r.get("path_ratio") is not None]
            clear = _vals(rs, "min_clearance_m")
            rows.append([
                name, mode, f"{len(reached)}/{len(rs) + len(errors)}", str(sum(r["collision"] for r in rs)), statuses,
                _fmt(max(ratios) if ratios else None, 3), mean_std(reached, "time_to_goal_s", 1),
                _fmt(float(clear.min()) if clear.size else None, 3), mean_std(rs, "control_error_m", 3),
            ])
            expect = rs[0]["expect"] if rs else "reachable"
            if expect == "unreachable":
                fast = [r for r in rs if r["status"] == "unreachable" and r["sim_time_s"] <= 1.0 and r["path_length_m"] < 0.05]
                target_rows.append([f"{name} ({mode}): unreachable within 1 s, not driving", f"{len(fast)}/{len(rs) + len(errors)}",
                                    _met(len(fast) == len(rs) + len(errors))])
            else:
                ok = len(reached) == len(rs) + len(errors) and not any(r["collision"] for r in rs)
                target_rows.append([f"{name} ({mode}): reached, no collision", f"{len(reached)}/{len(rs) + len(errors)}", _met(ok)])
                if ratios and name != "fast_crossers":
                    target_rows.append([f"{name} ({mode}): path <= {limit:.2f} x reference", f"max {max(ratios):.3f}",
                                        _met(max(ratios) <= limit)])
    table = markdown_table(
        ["scenario", "perception", "reached", "collisions", "outcomes", "path / reference (max)", "time to goal [s]",
         "min clearance [m]", "control error RMS [m]"], rows)
    return table + "\n\n" + markdown_table(["target (issue 9)", "measured", ""], target_rows)


def accuracy_section(rows: Sequence[dict[str, Any]]) -> str:
    near = [r for r in rows if r["range_m"] <= 4.0 and not math.isnan(r["centre_err_mean_m"])]
    worst = max((r["centre_err_mean_m"] for r in near), default=math.nan)
    worst95 = max((r["centre_err_p95_m"] for r in near), default=math.nan)
    verdict = (f"Target: centre error <= 0.1 m within 4 m. Measured within 4 m: the worst range's mean "
               f"centre error is {worst:.3f} m and its p95 {worst95:.3f} m ({_met(worst95 <= 0.1)} for p95, "
               f"{_met(worst <= 0.1)} for the mean).")
    return verdict + "\n\n" + perception_accuracy.markdown(rows)


def figures(result: dict[str, Any], fig_dir: Path) -> dict[str, Path]:
    main = result["main"]
    runs = [r for r in main["runs"] if r["status"] != "error"]
    out: dict[str, Path] = {}
    for name, sc in main["scenarios"].items():
        if name.startswith("random:") and name != next((n for n in main["scenarios"] if n.startswith("random:")), None):
            continue  # one random field is enough for a picture
        mine = [r for r in runs if r["scenario"] == name]
        if mine:
            out[name] = nav_figures.trajectories_figure(sc, mine, main["references"][name], fig_dir / f"trajectories_{safe_name(name)}.png")
    envs = [e for e in PAPER_ENVS if any(r["scenario"] == e for r in runs)]
    series = {p: [_mean_control_error(runs, e, p) for e in envs] for p in ("dwa-mpa", "dwa-impa")}
    if envs:
        out["fig7"] = nav_figures.bar_figure(envs, series, "control error (RMS to the planned path) [m]",
                                             "control error per environment (paper figure 7)", fig_dir / "control_error.png",
                                             limit=0.1, limit_label="paper's claim: < 0.1")
        out["fig7_time"] = control_error_time_figure(runs, envs, fig_dir / "control_error_time.png")
    curves: dict[str, list[list[float]]] = {"original": [], "improved": []}
    for r in result["study"]:
        if r["scenario"] == "env3":
            curves[r["variant"]].append(r["history"])
    conv = nav_figures.convergence_figure(curves, fig_dir / "mpa_convergence.png", "global planner on env3: best fitness per iteration")
    if conv:
        out["convergence"] = conv
    curves_u = {"original": [], "improved": []}  # type: dict[str, list[list[float]]]
    for r in result["study"]:
        if r["scenario"] == "u_trap_deep":
            curves_u[r["variant"]].append(r["history"])
    conv_u = nav_figures.convergence_figure(curves_u, fig_dir / "mpa_convergence_u_trap_deep.png",
                                            "global planner on u_trap_deep: best fitness per iteration")
    if conv_u:
        out["convergence_u"] = conv_u
    hist = nav_figures.step_time_figure(runs, fig_dir / "step_time_histogram.png")
    if hist:
        out["hist"] = hist
    return out


def _mean_control_error(runs: Sequence[dict[str, Any]], env: str, planner: str) -> float:
    v = _vals([r for r in runs if r["scenario"] == env and r["planner"] == planner], "control_error_m")
    return float(v.mean()) if v.size else 0.0


def control_error_time_figure(runs: Sequence[dict[str, Any]], envs: Sequence[str], path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(envs), 1, figsize=(7, 2.2 * len(envs)), sharex=True, squeeze=False)
    for ax, env in zip(axes[:, 0], envs, strict=True):
        for planner in ("dwa-mpa", "dwa-impa"):
            r = next((r for r in runs if r["scenario"] == env and r["planner"] == planner and r["seed"] == 0), None)
            if r is None or not r.get("path_error_m"):
                continue
            e = np.array([np.nan if x is None else x for x in r["path_error_m"]], dtype=float)
            ax.plot(np.arange(len(e)) * 0.1, e, color=nav_figures.PLANNER_COLOURS[planner], lw=1.0, label=planner)
        ax.axhline(0.1, color="k", ls="--", lw=0.8)
        ax.set_ylabel(f"{env}\nerror [m]")
        ax.legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle("distance from the robot to its planned path (seed 0)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def document(result: dict[str, Any], figs: dict[str, Path], docs: Path, command: str) -> str:
    main = result["main"]
    plan = Plan(**result.get("plan", {}))
    load = result.get("load", {})
    load_text = (
        "load average (1 min) at the " + " and the ".join(f"{k} {v[0]:.1f}" for k, v in load.items())
        if load
        else "load average not recorded"
    )
    runs = main["runs"]
    errors = [r for r in runs if r["status"] == "error"]
    rel = lambda p: os.path.relpath(p, docs)  # noqa: E731
    walls = result["walls"]
    wall_line = ", ".join(f"{k} {v / 60:.1f} min" for k, v in walls.items())
    n_random = sum(1 for n in main["scenarios"] if n.startswith("random:"))
    parts = [
        "# Results",
        "",
        f"Regenerated by `{command}` (commit {result.get('commit', 'unknown')}, {result.get('date', 'date unknown')}, "
        f"{os.cpu_count()} cores, Python {platform.python_version()}, {plan.jobs} parallel jobs). "
        f"Wall time: {wall_line}; {load_text}. Every figure below is as "
        "measured, misses included. Timings are wall-clock on this shared machine (other work ran beside "
        "it): compare them with each other, not with a robot's computer. The controller's global planner "
        "is anytime with a 0.5 s wall-clock budget, so a loaded machine also cuts its MPA runs short.",
        "",
        "Setup: the World of `firmware_sim.world` (true geometry, 100 Hz drive physics with the random "
        "wheel disturbance on, see docs/simulator.md), perception `ideal` (the true pose, encoder wheel "
        "speeds, the obstacles as the planner models them), and the project's `Controller` at 10 Hz: "
        "`classic-dwa` (textbook DWA toward the goal), `dwa-mpa` (global path by the original MPA, "
        "pseudo-distance DWA with MPA refinement, OSQP safety filter), `dwa-impa` (the same with the "
        "improved MPA, the paper's method). "
        f"{plan.seeds} seeds per scenario and planner; {n_random} random fields "
        f"(density {plan.random_density:g} obstacles per 100 m², one seed each).",
        "",
    ]
    if errors:
        parts += [f"**{len(errors)} runs failed with an exception** (see the raw records): "
                  + "; ".join(sorted({r['error'] for r in errors}))[:800], ""]
    parts += ["## Our targets", "", targets_section(runs), "", "Collisions (speed 0: the robot stood still and was hit):", "",
              collisions_section(runs), ""]
    parts += [
        "## The paper's experiments redone (env1-3)",
        "",
        "Paper: collision-free navigation in all three environments, control error < 0.1, response "
        "<= 0.5 s (table 2 lists 1.0-1.5 s for the method), smoothness 0.82 ± 0.10 rad/m at best (table 3).",
        "",
        paper_section(runs),
        "",
        "Control error: the paper's eq 23, e = sqrt(sum (x - x_d)² + (y - y_d)²), is a root of a sum "
        "that grows with the number of samples; we report the root *mean* square over the run of the "
        "distance from the driven position to the controller's current global path (classic-dwa has no "
        "planned path: —). Response time: the controller's step (p50, p99 of each run; global plans "
        "excluded) and the global plan's wall time. Smoothness: cumulative |Δyaw| of the driven "
        "trajectory per metre driven.",
        "",
    ]
    for env in PAPER_ENVS:
        if env in figs:
            parts += [f"![{env} trajectories]({rel(figs[env])})", ""]
    if "fig7" in figs:
        parts += ["Figure 7 redone: control error per environment (mean over seeds) and over time (seed 0).", "",
                  f"![control error]({rel(figs['fig7'])})", "", f"![control error over time]({rel(figs['fig7_time'])})", ""]
    parts += ["### Table 2 redone: response time vs MPA iterations", "",
              f"One cold global plan on env3 (improved MPA, population 50, no restarts, no wall-clock cut), "
              f"{plan.table2_seeds} seeds per row; the paper's column is its method's response time.", "",
              table2_section(result["table2"]), ""]
    parts += ["### Table 3 redone: smoothness vs MPA iterations", "",
              f"Closed loop, dwa-impa, env1-3, {plan.table3_seeds} seed(s) each, the global planner's MPA iteration count "
              f"set to the row's value (the controller's default is {GlobalPlannerParams().mpa.iterations}).", "", table3_section(result["table3"]), ""]
    parts += [
        "## Improved vs original MPA (global planner)",
        "",
        f"{plan.mpa_runs} cold plans per variant and scenario, each a full run of "
        f"{GlobalPlannerParams().mpa.iterations} iterations x {GlobalPlannerParams().mpa.population} "
        "individuals (the controller's settings, no restarts, no wall-clock cut; the improved variant "
        "spends one more population evaluation per iteration in the first third). Escape = the plan is "
        "collision-free (it goes around the U instead of into its pocket). Iterations to converge = the "
        "first iteration within 1 % of the run's final best fitness. Paper: 48 -> 32 iterations, U-trap "
        "escape 33 % -> 92 %, paths 7.5 % shorter (50 runs).",
        "",
        study_section(result["study"]),
        "",
    ]
    for key in ("convergence", "convergence_u"):
        if key in figs:
            parts += [f"![MPA convergence]({rel(figs[key])})", ""]
    parts += ["## Other scenarios", "", other_section(runs), ""]
    if result.get("sensors"):
        parts += [
            "## Perception: simulated sensors vs ideal",
            "",
            "`--perception sensors`: the four ultrasonic twins' A02YYUW bytes go through the driver's parser, "
            "the camera twin's frames through a JPEG round trip and the camera perception (floor "
            "segmentation, inverse perspective mapping, circle fitting), and the fusion pipeline (tracker) "
            "builds the obstacles; the pose is the true pose. Same controller (dwa-impa). Target: zero "
            f"collisions in sensors mode on env1-3. {plan.sensor_seeds} seeds per scenario.",
            "",
            sensors_section(result["sensors"], runs),
            "",
            "Camera obstacle accuracy by range (cylinders of radius 0.2-0.5 m at five bearings, rendered by "
            "the twin, JPEG quality 85, 320 x 240; `python -m robotd.bench.perception_accuracy` gives the "
            "full table with square prisms):",
            "",
            accuracy_section(result["accuracy"]),
            "",
        ]
    if result.get("structured"):
        parts += [
            "## Structured worlds: mazes, rooms, corridors (issue 9)",
            "",
            "`dwa-impa` only (the other planners time out in these worlds), "
            f"{result['plan'].get('structured_seeds', 2)} seeds, ideal perception and, on "
            f"{', '.join(result['plan'].get('structured_sensors', []))}, the simulated sensors (unknown space counts as free: "
            "the robot re-plans as walls come into view). The route layer (robotd/planning/route.py) supplies the "
            "topology; the MPA optimises the B-spline path inside it. fast_crossers: six discs crossing at "
            "0.45-0.5 m/s; its path ratio is not a target (the robot waits for and dodges the crossers).",
            "",
            structured_section(result["structured"], result.get("structured_sensors", [])),
            "",
        ]
    for name in OTHER_SCENARIOS:
        if name in figs:
            parts += [f"![{name}]({rel(figs[name])})", ""]
    rnd_fig = next((figs[n] for n in figs if n.startswith("random:")), None)
    if rnd_fig:
        parts += [f"![a random field]({rel(rnd_fig)})", ""]
    if "hist" in figs:
        parts += ["## Per-step timing", "", f"![step time histogram]({rel(figs['hist'])})", ""]
    return "\n".join(parts)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="robotd.bench.nav_results", description="regenerate docs/results.md")
    ap.add_argument("--docs", type=Path, default=Path("docs"), help="where results.md and figures/ go (default docs)")
    ap.add_argument("--raw", type=Path, default=Path("bench-out/results"), help="raw JSON records (default bench-out/results)")
    ap.add_argument("--from-raw", type=Path, help="re-render the document from a results.json, running nothing")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--seeds", type=int, help="closed-loop seeds per scenario and planner (default 3)")
    ap.add_argument("--mpa-runs", type=int, help="plans per variant in the MPA study (default 50)")
    ap.add_argument("--random-fields", type=int, help="random fields in the closed loop (default 10)")
    ap.add_argument("--quick", action="store_true", help="a tiny run to check the pipeline")
    ap.add_argument("--reduced", action="store_true", help="every section with fewer seeds and sweeps")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    words = argv if argv is not None else sys.argv[1:]
    if args.from_raw:
        result = from_raw(json.loads(args.from_raw.read_text()))
        command = result.get("command", "scripts/results")
    else:
        plan = Plan.quick(args.jobs) if args.quick else Plan.reduced(args.jobs) if args.reduced else Plan(jobs=args.jobs)
        for attr, val in (("seeds", args.seeds), ("mpa_runs", args.mpa_runs), ("random_fields", args.random_fields)):
            if val is not None:
                setattr(plan, attr, val)
        result = run_all(plan, progress=not args.quiet)
        command = " ".join(["scripts/results", *words])
        result["command"] = command
        args.raw.mkdir(parents=True, exist_ok=True)
        (args.raw / "results.json").write_text(json.dumps(to_raw(result), allow_nan=False))
        result = from_raw(to_raw(result))
    figs = figures(result, args.docs / "figures")
    (args.docs / "results.md").write_text(document(result, figs, args.docs, command))
    print(f"wrote {args.docs / 'results.md'} and {len(figs)} figures")
    if "walls" in result:
        print(f"wall time: {result['walls']['total'] / 60:.1f} min")
    return 0


if __name__ == "__main__":
    sys.exit(main())
