"""The perception accuracy benchmark runs and scores (a tiny grid; the figures come from the CLI)."""

from __future__ import annotations

import json
import math

from robotd.bench.perception_accuracy import main, markdown, run, summarise


def test_small_grid_scores_every_case():
    results = run(ranges=(2.0, 5.0), sizes=(0.35,), bearings=(0.0, 0.4), shapes=("circle",), seeds=1)
    assert len(results) == 4
    assert all(r.detected for r in results)
    near = [r for r in results if r.case.range == 2.0]
    assert all(r.centre_error < 0.1 for r in near)
    rows = summarise(results)
    assert [row["range_m"] for row in rows] == [2.0, 5.0]
    assert all(row["detected"] == 1.0 and math.isfinite(row["centre_err_mean_m"]) for row in rows)
    assert markdown(rows).count("\n") == 3


def test_obstacle_beyond_range_is_not_detected():
    (result,) = run(ranges=(5.5,), sizes=(0.3,), bearings=(0.0,), shapes=("circle",), seeds=1, max_range=4.0)
    assert not result.detected and math.isnan(result.centre_error)


def test_cli_writes_json(tmp_path, capsys):
    out = tmp_path / "acc.json"
    assert main(["--seeds", "1", "--shape", "circle", "--ranges", "3", "--sizes", "0.3", "--bearings", "0,0.3",
                 "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert len(data["cases"]) == 2 and data["summary"][0]["range_m"] == 3.0
    assert "| circle |" in capsys.readouterr().out
