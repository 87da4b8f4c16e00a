import argparse
import json

import pytest

from robotd.bench import optimizer, timing


def run(module, argv):
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest="command", required=True)
    module.register(sub)
    args = parser.parse_args(argv)
    return args.func(args)


def test_optimizer_json_has_the_documented_keys(tmp_path, capsys):
    out = tmp_path / "opt.json"
    assert run(optimizer, ["optimizer", "--function", "rastrigin", "--dim", "5", "--population", "10", "--iterations", "30", "--seeds", "2", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    for key in ("function", "variant", "dim", "population", "iterations", "evaluations", "best", "mean", "std", "wall_s"):
        assert key in data
    assert data["evaluations"] == 2 * 10 * 30 and len(data["best"]) == 2
    assert data["mean"] == pytest.approx(sum(data["best"]) / 2)
    assert "rastrigin" in capsys.readouterr().out


@pytest.mark.slow
def test_timing_json_has_the_documented_keys(tmp_path):
    out = tmp_path / "timing.json"
    assert run(timing, ["timing", "--steps", "20", "--plans", "1", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    for key in ("step_ms_p50", "step_ms_p99", "qp_ms_p50", "qp_ms_p99", "global_plan_ms"):
        assert isinstance(data[key], float) and data[key] > 0
    assert data["obstacles"] >= 30
