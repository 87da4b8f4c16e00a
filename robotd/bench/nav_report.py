"""Markdown summary of navigation runs: one row per scenario x planner (means, spreads, rates)."""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np


def _values(runs: Iterable[dict[str, Any]], key: str) -> np.ndarray:
    out = [r[key] for r in runs if r.get(key) is not None and math.isfinite(r[key])]
    return np.asarray(out, dtype=float)


def mean_std(runs: Sequence[dict[str, Any]], key: str, digits: int = 2) -> str:
    """'mean ± std' of a record field over the runs that have it; '—' when none do."""
    v = _values(runs, key)
    if v.size == 0:
        return "—"
    if v.size == 1:
        return f"{v[0]:.{digits}f}"
    return f"{v.mean():.{digits}f} ± {v.std(ddof=1):.{digits}f}"


def median_of(runs: Sequence[dict[str, Any]], key: str, digits: int = 1) -> str:
    v = _values(runs, key)
    return "—" if v.size == 0 else f"{np.median(v):.{digits}f}"


def max_of(runs: Sequence[dict[str, Any]], key: str, digits: int = 2) -> str:
    v = _values(runs, key)
    return "—" if v.size == 0 else f"{v.max():.{digits}f}"


def min_of(runs: Sequence[dict[str, Any]], key: str, digits: int = 2) -> str:
    v = _values(runs, key)
    return "—" if v.size == 0 else f"{v.min():.{digits}f}"


def rate(runs: Sequence[dict[str, Any]], status: str) -> str:
    n = sum(1 for r in runs if r["status"] == status)
    return f"{n}/{len(runs)}"


def group(runs: Iterable[dict[str, Any]]) -> dict[tuple[str, str], list[dict[str, Any]]]:
    """Runs by (scenario, planner), in first-seen order."""
    out: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for r in runs:
        out[(r["scenario"], r["planner"])].append(r)
    return dict(out)


SUMMARY_COLUMNS = (
    "scenario",
    "planner",
    "reached",
    "collision",
    "timeout",
    "unreachable",
    "error",
    "time to goal [s]",
    "path [m]",
    "reference [m]",
    "path / ref (max)",
    "smoothness [rad/m]",
    "control error [m]",
    "min clearance [m]",
    "step p50 / p99 [ms]",
    "replan p50 [ms]",
)


def summary_rows(runs: Iterable[dict[str, Any]]) -> list[list[str]]:
    rows = []
    for (scenario, planner), rs in group(runs).items():
        reached = [r for r in rs if r["status"] == "reached"]
        rows.append(
            [
                scenario,
                planner,
                rate(rs, "reached"),
                rate(rs, "collision"),
                rate(rs, "timeout"),
                rate(rs, "unreachable"),
                rate(rs, "error"),
                mean_std(reached, "time_to_goal_s", 1),
                mean_std(reached, "path_length_m", 2),
                min_of(rs, "reference_length_m", 2),
                f"{mean_std(reached, 'path_ratio', 3)} ({max_of(reached, 'path_ratio', 3)})",
                mean_std(reached, "smoothness_rad_per_m", 3),
                mean_std(rs, "control_error_m", 3),
                min_of(rs, "min_clearance_m", 3),
                f"{median_of(rs, 'step_ms_p50')} / {median_of(rs, 'step_ms_p99')}",
                median_of(rs, "replan_ms_p50", 0),
            ]
        )
    return rows


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def summary_markdown(runs: Sequence[dict[str, Any]], title: str = "Navigation benchmark") -> str:
    """The summary document: the table plus how to read it."""
    table = markdown_table(SUMMARY_COLUMNS, summary_rows(runs))
    notes = (
        "Means ± sample standard deviations over the seeds; time, path, path/ref and smoothness over the "
        "runs that reached the goal; control error = RMS distance from the driven position to the "
        "controller's current global path (— for classic-dwa, which has none); min clearance = smallest "
        "true footprint-to-geometry distance of any run; step and replan times are medians over runs of "
        "each run's percentile (wall-clock, this machine)."
    )
    return f"# {title}\n\n{table}\n\n{notes}\n"
