"""Fault specs of the rig: the text form, validation with clear reasons, the timed schedule."""

from __future__ import annotations

import pytest

from firmware_sim.rig import FaultError, FaultSchedule, FaultSpec, parse_fault
from hal.motors.odrive_protocol import AxisError


@pytest.mark.parametrize(
    ("text", "kind", "target", "value", "start", "end"),
    [
        ("can_loss=0.3", "can_loss", "both", 0.3, 0.0, None),
        ("can-loss:rx=0.5@2", "can_loss", "rx", 0.5, 2.0, None),
        ("can_delay:tx=0.05@1-3.5", "can_delay", "tx", 0.05, 1.0, 3.5),
        ("can_silent:left@5-10", "can_silent", "left", None, 5.0, 10.0),
        ("motor_error:right@3", "motor_error", "right", int(AxisError.MOTOR_FAILED), 3.0, None),
        ("motor_error:left=0x100", "motor_error", "left", 0x100, 0.0, None),
        ("serial_garbage:front_left=0.5", "serial_garbage", "front_left", 0.5, 0.0, None),
        ("serial_bad_checksum=1", "serial_bad_checksum", "all", 1.0, 0.0, None),
        ("serial_stop:left@2-4", "serial_stop", "left", None, 2.0, 4.0),
        ("serial_stick:all=800", "serial_stick", "all", 800, 0.0, None),
        ("camera=frozen@6", "camera", "camera", "frozen", 6.0, None),
    ],
)
def test_text_form_parses_and_round_trips(
    text: str, kind: str, target: str, value: object, start: float, end: float | None
) -> None:
    spec = parse_fault(text)
    assert (spec.kind, spec.target, spec.value, spec.start, spec.end) == (kind, target, value, start, end)
    assert parse_fault(spec.describe()) == spec


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ("bogus=1", "unknown kind 'bogus'"),
        ("can_loss=1.5", "fraction in [0, 1]"),
        ("can_loss", "needs a value"),
        ("can_loss=nan", "finite"),
        ("can_loss=lots", "must be a number"),
        ("can_loss:sideways=0.1", "rx, tx, both"),
        ("can_silent:middle", "left, right, both"),
        ("can_silent:left=1", "takes no value"),
        ("motor_error:left@1-2", "no end time"),
        ("serial_stick:left=-3", "0..65535"),
        ("serial_stick:left=1.5", "0..65535"),
        ("camera=melted", "frozen, lost, stalled"),
        ("camera=frozen@later", "START or START-END"),
        ("camera=frozen@5-2", "after start"),
        ("serial_stop:", "empty target"),
    ],
)
def test_bad_specs_name_the_problem(text: str, reason: str) -> None:
    with pytest.raises(FaultError, match=reason.replace("[", r"\[").replace("]", r"\]")):
        parse_fault(text)


def test_schedule_switches_each_fault_once_in_time_order() -> None:
    a = parse_fault("camera=frozen@1-3")
    b = parse_fault("serial_stop:left@2")
    c = parse_fault("can_loss=0.2")
    schedule = FaultSchedule([a, b, c])
    assert schedule.due(0.0) == [(c, True)]
    assert schedule.due(0.5) == []
    assert schedule.due(2.5) == [(a, True), (b, True)]
    assert not schedule.finished
    assert schedule.due(10.0) == [(a, False)]
    assert schedule.finished
    assert schedule.due(20.0) == []


def test_a_short_fault_passed_in_one_check_goes_on_then_off() -> None:
    spec = parse_fault("can_silent:right@1-1.05")
    other = parse_fault("can_silent:right@1.05")
    assert FaultSchedule([other, spec]).due(2.0) == [(spec, True), (spec, False), (other, True)]


def test_spec_model_rejects_unknown_fields() -> None:
    with pytest.raises(ValueError, match="extra"):
        FaultSpec(kind="camera", value="lost", colour="red")  # type: ignore[call-arg]
