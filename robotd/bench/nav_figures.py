"""PNG figures of navigation runs (matplotlib, Agg backend): trajectories over the obstacle map (as
the paper's figure 6), MPA convergence curves, per-step timing histogram, control error over time.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from firmware_sim.world import Scenario, World
from firmware_sim.world.reference_path import ReferencePath

PLANNER_COLOURS = {"classic-dwa": "tab:orange", "dwa-mpa": "tab:blue", "dwa-impa": "tab:green"}


def _colour(planner: str) -> str:
    return PLANNER_COLOURS.get(planner, "tab:purple")


def draw_map(ax: Any, scenario: Scenario) -> None:
    """Obstacles at t = 0 (moving ones hatched, with their velocity), the border, start and goal."""
    world = World(scenario)
    for i, outline in enumerate(world.outlines()):
        spec = scenario.obstacles[i]
        moving = spec.velocity != (0.0, 0.0)
        ax.fill(outline[:, 0], outline[:, 1], facecolor="0.75", edgecolor="0.3", lw=0.6, hatch="//" if moving else None)
        if moving:
            c = outline[:-1].mean(axis=0)
            ax.arrow(c[0], c[1], 3 * spec.velocity[0], 3 * spec.velocity[1], width=0.05, color="0.3")
    w, h = scenario.world.width, scenario.world.height
    ax.plot([0, w, w, 0, 0], [0, 0, h, h, 0], color="k", lw=1.2)
    ax.plot(scenario.start.x, scenario.start.y, "o", color="k", ms=6)
    ax.plot(scenario.goal.x, scenario.goal.y, "*", color="crimson", ms=12)
    ax.add_patch(plt.Circle((scenario.goal.x, scenario.goal.y), scenario.goal.tolerance, fill=False, color="crimson"))
    ax.set_xlim(-0.5, w + 0.5)
    ax.set_ylim(-0.5, h + 0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def trajectories_figure(
    scenario: Scenario, runs: Sequence[dict[str, Any]], reference: ReferencePath | None, path: Path
) -> Path:
    """Every run's driven trajectory over the map of one scenario, coloured by planner."""
    fig, ax = plt.subplots(figsize=(7, 7))
    draw_map(ax, scenario)
    if reference is not None:
        ax.plot(reference.path[:, 0], reference.path[:, 1], "k--", lw=1.0, label=f"reference ({reference.length:.1f} m)")
    labelled: set[str] = set()
    for r in runs:
        traj = np.asarray(r["trajectory"], dtype=float)
        if traj.size == 0:
            continue
        label = None if r["planner"] in labelled else r["planner"]
        labelled.add(r["planner"])
        ax.plot(traj[:, 1], traj[:, 2], color=_colour(r["planner"]), lw=1.0, alpha=0.8, label=label)
        if r["status"] == "collision":
            ax.plot(traj[-1, 1], traj[-1, 2], "x", color="red", ms=10, mew=2)
    ax.set_title(f"{scenario.name}: trajectories ({len(runs)} runs)")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def convergence_figure(curves: Mapping[str, Sequence[Sequence[float]]], path: Path, title: str) -> Path | None:
    """Best fitness per MPA iteration: thin lines per run, thick median per variant (log y)."""
    if not any(len(c) for c in curves.values()):
        return None
    fig, ax = plt.subplots(figsize=(7, 4.5))
    palette = {"original": "tab:blue", "improved": "tab:green", "dwa-mpa": "tab:blue", "dwa-impa": "tab:green"}
    for name, curves_of_name in curves.items():
        runs = [np.asarray(c, dtype=float) for c in curves_of_name if len(c)]
        if not runs:
            continue
        colour = palette.get(name, "tab:purple")
        for c in runs:
            ax.plot(np.arange(1, len(c) + 1), c, color=colour, alpha=0.15, lw=0.7)
        n = min(len(c) for c in runs)
        med = np.median(np.stack([c[:n] for c in runs]), axis=0)
        ax.plot(np.arange(1, n + 1), med, color=colour, lw=2.2, label=f"{name} (median of {len(runs)})")
    ax.set_yscale("log")
    ax.set_xlabel("iteration")
    ax.set_ylabel("best fitness (path cost) [m]")
    ax.set_title(title)
    ax.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def step_time_figure(runs: Sequence[dict[str, Any]], path: Path) -> Path | None:
    """Histogram of the controller's per-step wall time, one series per planner (log x)."""
    by: dict[str, list[float]] = {}
    for r in runs:
        by.setdefault(r["planner"], []).extend(r.get("step_ms") or [])
    values = [v for vs in by.values() for v in vs if v > 0]
    if not values:
        return None
    bins = np.logspace(np.log10(max(min(values), 1e-2)), np.log10(max(values) * 1.01), 60)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for planner, vs in by.items():
        ax.hist(vs, bins=bins.tolist(), histtype="step", lw=1.5, color=_colour(planner), label=f"{planner} ({len(vs)} steps)")
    ax.axvline(100.0, color="k", ls=":", lw=1.0, label="control period (100 ms)")
    ax.set_xscale("log")
    ax.set_xlabel("controller step wall time [ms] (global plans excluded)")
    ax.set_ylabel("steps")
    ax.set_title("per-step timing")
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def bar_figure(
    labels: Sequence[str], series: Mapping[str, Sequence[float]], ylabel: str, title: str, path: Path,
    limit: float | None = None, limit_label: str = "",
) -> Path:
    """Grouped bars: one group per label, one bar per series (e.g. control error per environment)."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    k = max(1, len(series))
    width = 0.8 / k
    x = np.arange(len(labels))
    for i, (name, vals) in enumerate(series.items()):
        ax.bar(x + (i - (k - 1) / 2) * width, vals, width, label=name, color=_colour(name))
    if limit is not None:
        ax.axhline(limit, color="k", ls="--", lw=1.0, label=limit_label)
    ax.set_xticks(x, labels)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
