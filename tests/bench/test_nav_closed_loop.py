"""Closed loop: the World's physics driven by the Controller, the benchmark's records and outputs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from firmware_sim.world import load_scenario, parse_scenario
from firmware_sim.world.reference_path import reference_path
from robotd.bench.cli import main as bench_main
from robotd.bench.nav import run_benchmark, write_outputs
from robotd.bench.nav_episode import run_episode

RECORD_FIELDS = (
    "scenario",
    "planner",
    "perception",
    "seed",
    "status",
    "collision",
    "min_clearance_m",
    "time_to_goal_s",
    "path_length_m",
    "reference_length_m",
    "smoothness_rad_per_m",
    "control_error_m",
    "step_ms_p50",
    "step_ms_p99",
    "replan_ms_p50",
    "trajectory",
)

SHORT = {
    "name": "short",
    "description": "a 12 m x 8 m field with one circle across the straight line",
    "world": {"width": 12.0, "height": 8.0},
    "start": {"x": 1.5, "y": 4.0, "yaw": 0.0},
    "goal": {"x": 10.0, "y": 4.2, "tolerance": 0.3},
    "time_limit": 60.0,
    "obstacles": [{"shape": "circle", "center": [6.0, 4.0], "radius": 0.8}],
}


def assert_lower_bound(record: dict) -> None:
    """The driven path is at least the reference, less the goal tolerance (the run stops that early)."""
    tolerance = 0.3
    assert record["path_length_m"] >= record["reference_length_m"] - tolerance - 1e-6, record["scenario"]


@pytest.mark.slow
def test_env1_reaches_the_goal_without_collision() -> None:
    sc = load_scenario("env1")
    ref = reference_path(sc)
    rec = run_episode(sc, "dwa-impa", seed=0, reference=ref)
    assert rec["status"] == "reached", {k: rec[k] for k in ("status", "final_goal_distance_m", "sim_time_s")}
    assert not rec["collision"]
    assert rec["min_clearance_m"] > 0.0
    assert rec["time_to_goal_s"] <= sc.time_limit
    assert rec["final_goal_distance_m"] <= sc.goal.tolerance
    assert_lower_bound(rec)


@pytest.mark.slow
def test_unreachable_goal_ends_unreachable_or_timeout_without_collision() -> None:
    sc = load_scenario("unreachable")
    rec = run_episode(sc, "dwa-impa", seed=0, reference=reference_path(sc))
    assert rec["status"] in ("unreachable", "timeout")
    assert not rec["collision"]
    assert rec["sim_time_s"] <= sc.time_limit + 1e-6
    assert rec["reference_length_m"] is None


@pytest.mark.slow
def test_benchmark_records_outputs_and_the_reference_lower_bound(tmp_path: Path) -> None:
    sc = parse_scenario(SHORT)
    result = run_benchmark([sc], planners=["dwa-impa", "classic-dwa"], seeds=[0], jobs=2, progress=False)
    written = write_outputs(result, tmp_path)
    data = json.loads((tmp_path / "runs.json").read_text())
    assert len(data["runs"]) == 2
    for rec in data["runs"]:
        for field in RECORD_FIELDS:
            assert field in rec, field
        assert rec["perception"] == "ideal"
        assert rec["status"] in ("reached", "collision", "timeout", "unreachable")
        assert len(rec["trajectory"][0]) == 6  # t, x, y, yaw, v, omega
        rows = rec["trajectory"]
        assert rows[1][0] - rows[0][0] == pytest.approx(0.1)  # at the control rate
        if rec["status"] == "reached":
            assert_lower_bound(rec)
    impa = next(r for r in data["runs"] if r["planner"] == "dwa-impa")
    assert impa["status"] == "reached" and not impa["collision"]
    assert impa["control_error_m"] is not None and impa["replan_ms_p50"] is not None
    summary = (tmp_path / "summary.md").read_text()
    assert "| short | dwa-impa | 1/1 |" in summary
    names = {p.name for p in written}
    assert {"runs.json", "summary.md", "trajectories_short.png", "step_time_histogram.png"} <= names
    assert all(p.stat().st_size > 0 for p in written)


def test_cli_rejects_bad_scenarios_and_modes(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert bench_main(["nav", "--scenario", "nowhere", "--output", str(tmp_path), "--quiet"]) == 2
    assert "nowhere" in capsys.readouterr().err
    assert bench_main(["nav", "--perception", "telepathy", "--output", str(tmp_path), "--quiet"]) == 2
    assert "telepathy" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        bench_main(["nav", "--planner", "a-star"])
