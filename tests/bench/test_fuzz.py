"""robotd-bench fuzz with a small count (the >= 1e5 figures are measured once: docs/fuzz.md)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from robotd.bench import fuzz
from robotd.bench.cli import main

SMALL = 300


@pytest.mark.parametrize("name", list(fuzz.TARGETS))
def test_no_crash_no_hang_no_nonfinite(name: str) -> None:
    rec = fuzz.fuzz_target(name, SMALL, seed=0, hang_limit=5.0)
    assert rec.inputs == SMALL
    assert rec.crashes == 0, rec.examples
    assert rec.hangs == 0, rec.examples
    if name != "config_loader":  # the config loader's inf/NaN is helper `safety`'s fix (issue 10 item 5)
        assert rec.accepted_nonfinite == 0, rec.examples
    assert rec.accepted + rec.rejected + rec.accepted_implausible + rec.accepted_nonfinite == SMALL


def test_inputs_are_deterministic_for_a_seed() -> None:
    a = fuzz.fuzz_target("a02yyuw_parser", 200, seed=3)
    b = fuzz.fuzz_target("a02yyuw_parser", 200, seed=3)
    assert (a.accepted, a.rejected, a.accepted_implausible) == (b.accepted, b.rejected, b.accepted_implausible)


def test_a_crash_and_a_hang_are_counted(monkeypatch: pytest.MonkeyPatch) -> None:
    def crashing() -> fuzz.Target:
        def run(item: object) -> str:
            raise KeyError("boom")

        return run

    def hanging() -> fuzz.Target:
        def run(item: object) -> str:
            while True:
                pass

        return run

    def nonfinite() -> fuzz.Target:
        return lambda item: (fuzz.Outcome.NONFINITE, "x = nan")

    inputs = fuzz.TARGETS["a02yyuw_parser"][1]
    monkeypatch.setitem(fuzz.TARGETS, "crashing", (crashing, inputs))
    monkeypatch.setitem(fuzz.TARGETS, "hanging", (hanging, inputs))
    monkeypatch.setitem(fuzz.TARGETS, "nonfinite", (nonfinite, inputs))
    assert fuzz.fuzz_target("crashing", 5).crashes == 5
    assert fuzz.fuzz_target("hanging", 2, hang_limit=0.05).hangs == 2
    rec = fuzz.fuzz_target("nonfinite", 3)
    assert rec.accepted_nonfinite == 3 and rec.examples[0] == "accepted non-finite: x = nan"


def test_cli_writes_the_records(tmp_path: Path) -> None:
    out = tmp_path / "fuzz.json"
    code = main(["fuzz", "--count", "50", "--parser", "odrive_driver", "--parser", "command_validator",
                 "--json", str(out)])
    records = json.loads(out.read_text())
    assert code == 0
    assert [r["parser"] for r in records] == ["odrive_driver", "command_validator"]
    for r in records:
        assert {"parser", "inputs", "crashes", "hangs", "accepted_nonfinite", "accepted_implausible"} <= set(r)
        assert r["inputs"] == 50


def test_the_driver_drops_implausible_encoder_estimates() -> None:
    import can

    from hal.motors import MotorsConfig
    from hal.motors import odrive_protocol as p
    from hal.motors.odrive_can import OdriveCanMotors

    driver = OdriveCanMotors(MotorsConfig(interface="virtual", channel="robotd-fuzz-test"))
    frame: can.Message = p.encode(0, p.EncoderEstimates(1.0, 3e38))  # finite float32, no wheel's speed
    driver._handle_frame(frame)
    assert driver.health.counters["malformed.implausible_encoder"] == 1
    assert driver.state().left.velocity is None
    driver._handle_frame(p.encode(0, p.EncoderEstimates(1.0, 0.2)))
    v = driver.state().left.velocity
    assert v is not None and math.isfinite(v)
