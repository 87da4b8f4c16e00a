"""The MPA study helpers and the results document's target checks."""

from __future__ import annotations

import pytest

from firmware_sim.world import parse_scenario
from robotd.bench.nav_mpa_study import iterations_to_converge, plan_once, study_params, summarise
from robotd.bench.nav_results import targets_section


def test_iterations_to_converge_is_the_first_within_one_percent() -> None:
    assert iterations_to_converge([10.0, 5.0, 2.0, 1.005, 1.0]) == 4
    assert iterations_to_converge([1.0, 1.0]) == 1
    assert iterations_to_converge([]) is None
    assert iterations_to_converge([5.0, float("inf")]) is None


def test_study_params_are_one_cold_full_run() -> None:
    p = study_params("original", iterations=30)
    assert p.mpa.variant == "original" and p.mpa.iterations == 30
    assert p.restarts == 0 and p.time_budget >= 1e5


def test_plan_once_and_summary_on_a_small_field() -> None:
    sc = parse_scenario(
        {
            "name": "small",
            "world": {"width": 12.0, "height": 8.0},
            "start": {"x": 1.5, "y": 4.0},
            "goal": {"x": 10.0, "y": 4.0},
            "time_limit": 60.0,
            "obstacles": [{"shape": "circle", "center": [6.0, 4.0], "radius": 0.8}],
        }
    )
    recs = [plan_once(sc, v, seed=0, iterations=20) for v in ("original", "improved")]
    for r in recs:
        assert r["iterations"] == 20 and len(r["history"]) == 20
        assert r["collision_free"]
        assert r["length_m"] > 8.5  # around the circle, longer than the straight 8.5 m
    s = summarise(recs)
    assert s[("small", "improved")]["success_rate"] == 1.0


def _rec(scenario: str, status: str, collision: bool = False, **kw: object) -> dict:
    base = {"scenario": scenario, "planner": "dwa-impa", "status": status, "collision": collision,
            "expect": "unreachable" if scenario == "unreachable" else "reachable", "path_ratio": 1.02,
            "smoothness_rad_per_m": 0.2, "control_error_m": 0.03, "turn_in_place_rad": 0.5}
    base.update(kw)
    return base


def test_targets_report_misses() -> None:
    ok = [_rec("env1", "reached"), _rec("unreachable", "unreachable")]
    text = targets_section(ok)
    assert "**missed**" not in text
    bad = [*ok, _rec("env2", "collision", collision=True, path_ratio=None), _rec("env3", "reached", path_ratio=1.3)]
    text = targets_section(bad)
    lines = {line.split("|")[1].strip(): line for line in text.splitlines()[2:]}
    assert "**missed**" in lines["zero collisions in every run (dwa-impa)"]
    assert "**missed**" in lines["success 100 % on env2"]
    assert "**missed**" in lines["path length <= 1.10 x reference"]
    assert "**missed**" not in lines["success 100 % on env1"]
    with pytest.raises(KeyError):
        lines["success 100 % on u_trap"]  # not run: not claimed
