"""A few cases of `robotd-bench faults` as a test: the real daemon on its twin, judged from outside
(zenoh events, the wheel command at the twin's axes). The whole bench: `robotd-bench faults`."""

from __future__ import annotations

import json

import pytest

from robotd.bench import faults
from robotd.bench.cli import main as bench_main

pytestmark = pytest.mark.timeout(300)


def _case(name: str) -> faults.FaultCase:
    return next(c for c in faults.cases() if c.name == name)


@pytest.mark.parametrize("name", ["malformed_estop", "bus_estop", "cycle_exceptions"])
def test_fault_is_detected_stops_the_robot_and_recovers(name: str, tmp_path) -> None:
    rec = faults.run_case(_case(name), tmp_path)
    assert rec.detected and rec.event in _case(name).expect, rec
    assert rec.stop_ms is not None, rec
    assert rec.recovered and not rec.collision, rec
    if _case(name).latched:
        assert rec.held, f"released without cmd/resume: {rec}"


def test_the_cli_writes_one_record_per_case(tmp_path) -> None:
    out = tmp_path / "faults.json"
    assert bench_main(["faults", "--case", "estop", "--json", str(out)]) == 0
    rows = json.loads(out.read_text())
    assert [r["fault"] for r in rows] == ["estop"]
    assert set(rows[0]) >= {"fault", "detected", "stop_ms", "event", "recovered", "collision"}
    assert rows[0]["detected"] and rows[0]["held"] and rows[0]["recovered"]


def test_every_fault_of_the_issue_has_a_case() -> None:
    names = {c.name for c in faults.cases()}
    assert names >= {"can_loss_30", "can_loss_100", "silent_node", "motor_error", "bus_estop", "serial_garbage",
                     "bad_checksums", "ultrasonic_stuck_far", "ultrasonic_stuck_near", "camera_frozen", "camera_lost",
                     "camera_rejected", "cycle_exceptions", "loop_stall", "estop", "malformed_estop", "estop_restart"}
    assert bench_main(["faults", "--case", "nope"]) == 2
