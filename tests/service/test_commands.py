"""Command validation: good commands pass with defaults filled in, bad ones are rejected with reasons;
stop and estop act on the key alone (a bad body is reported, never refused)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from robotd.planning.types import Goal
from robotd.service.commands import (
    MAX_PAYLOAD_BYTES,
    Decision,
    GoalPolicy,
    OperatorCommand,
    Workspace,
    make_reply,
    validate_command,
)

POLICY = GoalPolicy(workspace=Workspace(x_min=0, x_max=30, y_min=0, y_max=30, margin=0.5))


def test_valid_goal_gets_the_default_tolerance() -> None:
    cmd = validate_command("goal", b'{"x": 12.5, "y": 3}', POLICY)
    assert cmd == OperatorCommand("goal", goal=Goal(12.5, 3.0, None, 0.3))


def test_goal_with_yaw_and_tolerance_and_schema_version() -> None:
    cmd = validate_command("goal", '{"schema_version": 1, "x": 1, "y": 2, "yaw": 7.0, "tolerance": 0.5}', POLICY)
    assert isinstance(cmd, OperatorCommand) and cmd.goal is not None
    assert cmd.goal.tolerance == 0.5
    assert cmd.goal.yaw == pytest.approx(7.0 - 2 * math.pi)  # wrapped into [-pi, pi]


@pytest.mark.parametrize(
    ("payload", "reason"),
    [
        (b'{"x": NaN, "y": 1}', "'x' must be a finite number"),
        (b'{"x": 1, "y": Infinity}', "'y' must be a finite number"),
        (b'{"x": 1, "y": -Infinity}', "'y' must be a finite number"),
        (b'{"x": 1e400, "y": 1}', "'x' must be a finite number"),
        (b'{"x": 1, "y": 1, "yaw": NaN}', "'yaw' must be a finite number"),
        (b'{"x": 40, "y": 1}', "outside the workspace (x in [0.5, 29.5] m, y in [0.5, 29.5] m)"),
        (b'{"x": 0.2, "y": 1}', "outside the workspace"),
        (b'{"x": 1, "y": -3}', "outside the workspace"),
        (b'{"x": 1, "y": ', "malformed JSON"),
        (b"x=1,y=2", "malformed JSON"),
        (b'{"x": 1}', "missing field 'y'"),
        (b'{"y": 1}', "missing field 'x'"),
        (b'{"x": 1, "y": 1, "z": 0}', "unknown field 'z'"),
        (b'{"x": "1", "y": 1}', "'x': input should be a valid number"),
        (b'{"x": true, "y": 1}', "'x': input should be a valid number"),
        (b'{"x": null, "y": 1}', "'x': input should be a valid number"),
        (b"[1, 2]", "payload must be a JSON object"),
        (b"", "missing payload"),
        (None, "missing payload"),
        (b'{"x": 1, "y": 1, "tolerance": 0}', "'tolerance' must lie in [0.05, 5] m"),
        (b'{"x": 1, "y": 1, "tolerance": -1}', "'tolerance' must lie in"),
        (b'{"x": 1, "y": 1, "schema_version": 2}', "'schema_version'"),
        (b'{"x": 1, "y": 1, "pad": "' + b"a" * MAX_PAYLOAD_BYTES + b'"}', "payload too large"),
    ],
)
def test_bad_goals_are_rejected_with_a_reason(payload: bytes | None, reason: str) -> None:
    result = validate_command("goal", payload, POLICY)
    assert isinstance(result, Decision) and not result.accepted
    assert reason in result.reason


@pytest.mark.parametrize("name", ["stop", "resume", "estop"])
def test_argumentless_commands_accept_an_empty_payload_or_a_reason(name: str) -> None:
    assert validate_command(name, None, POLICY) == OperatorCommand(name)
    assert validate_command(name, b"", POLICY) == OperatorCommand(name)
    assert validate_command(name, b'{"reason": "bench test"}', POLICY) == OperatorCommand(name, note="bench test")


def test_resume_with_a_bad_body_is_rejected() -> None:
    rejected = validate_command("resume", b'{"speed": 1}', POLICY)
    assert isinstance(rejected, Decision) and "unknown field 'speed'" in rejected.reason


@pytest.mark.parametrize("name", ["stop", "estop"])
@pytest.mark.parametrize(
    ("payload", "why"),
    [
        (b"garbage", "malformed JSON"),
        (b'{"reason": 5}', "'reason'"),
        (b'{"reason": "' + b"r" * 250 + b'"}', "'reason'"),
        (b'{"speed": 1}', "unknown field 'speed'"),
        (b"[1, 2]", "payload must be a JSON object"),
        (b"\xff\xfe\x00\x80", "malformed JSON"),
        (b'{"reason": "x", "schema_version": 7}', "'schema_version'"),
        (b"{" * 5000, "payload too large"),
        (b'{"reason": "' + b"a" * MAX_PAYLOAD_BYTES + b'"}', "payload too large"),
        (b"null", "payload must be a JSON object"),
        (b"[" * 3000 + b"]" * 3000, "payload too large"),
    ],
)
def test_stop_and_estop_act_on_any_body_and_say_what_was_malformed(name: str, payload: bytes, why: str) -> None:
    cmd = validate_command(name, payload, POLICY)
    assert isinstance(cmd, OperatorCommand) and cmd.name == name
    assert cmd.malformed.startswith("body malformed") and why in cmd.malformed


def test_a_readable_reason_survives_a_malformed_body() -> None:
    cmd = validate_command("estop", b'{"reason": "bumper hit", "speed": 1}', POLICY)
    assert isinstance(cmd, OperatorCommand) and cmd.note == "bumper hit" and "unknown field 'speed'" in cmd.malformed
    long = validate_command("estop", b'{"reason": "' + b"r" * 250 + b'"}', POLICY)
    assert isinstance(long, OperatorCommand) and long.note == "r" * 200


@given(st.binary(max_size=600) | st.text(max_size=300))
@settings(max_examples=300, deadline=None)
def test_estop_is_never_refused_whatever_the_body(payload: bytes | str) -> None:
    for name in ("estop", "stop"):
        cmd = validate_command(name, payload, POLICY)
        assert isinstance(cmd, OperatorCommand) and cmd.name == name
        assert len(cmd.note) <= 200


def test_unknown_command_is_rejected() -> None:
    result = validate_command("selfdestruct", b"{}", POLICY)
    assert isinstance(result, Decision) and "unknown command 'selfdestruct'" in result.reason


def test_several_errors_are_all_named() -> None:
    result = validate_command("goal", b'{"x": NaN, "q": 1}', POLICY)
    assert isinstance(result, Decision)
    assert "'x' must be a finite number" in result.reason
    assert "missing field 'y'" in result.reason
    assert "unknown field 'q'" in result.reason


def test_workspace_and_policy_validation() -> None:
    with pytest.raises(ValidationError, match="workspace is empty"):
        Workspace(x_min=0, x_max=1, y_min=0, y_max=10, margin=0.5)
    with pytest.raises(ValidationError, match="finite"):
        Workspace(x_min=0, x_max=math.inf, y_min=0, y_max=10)
    with pytest.raises(ValidationError, match="default_tolerance"):
        GoalPolicy(workspace=POLICY.workspace, default_tolerance=10.0)
    with pytest.raises(ValidationError, match="extra"):
        Workspace(x_min=0, x_max=1, y_min=0, y_max=1, z_max=3)


def test_reply_echoes_the_goal_as_driven() -> None:
    cmd = validate_command("goal", b'{"x": 2, "y": 3}', POLICY)
    assert isinstance(cmd, OperatorCommand)
    reply = make_reply("r1", "goal", Decision.accept(), cmd)
    assert reply.status == "accepted" and reply.reason == "ok"
    assert reply.goal is not None and (reply.goal.x, reply.goal.y, reply.goal.tolerance) == (2.0, 3.0, 0.3)
    rejected = make_reply("r1", "goal", Decision.reject("e-stop latched"), cmd)
    assert rejected.status == "rejected" and rejected.reason == "e-stop latched" and rejected.goal is None
