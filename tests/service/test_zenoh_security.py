"""The shipped example (examples/zenoh): user/password login and the access-control policy.

The robot runs exactly the example's [zenoh] section, with only the listen endpoint moved to a
free port on 127.0.0.1 and the credentials file taken from the repository.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest
import zenoh

from robotd.service.commands import Decision, GoalPolicy, OperatorCommand, Workspace
from robotd.service.zenoh_config import ZenohAuth, ZenohConfig, client_config, read_password
from robotd.service.zenoh_link import (
    CommandServer,
    TelemetryPublisher,
    ZenohLinkError,
    fetch_latest,
    open_client,
    open_session,
    send_command,
)

from . import samples
from .conftest import wait_until

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "zenoh"


def _example_config(port: int) -> ZenohConfig:
    section = tomllib.loads((EXAMPLE / "robotd-zenoh.toml").read_text())["zenoh"]
    cfg = ZenohConfig.model_validate(section)
    return cfg.model_copy(
        update={
            "listen": [f"tcp/127.0.0.1:{port}"],
            "auth": ZenohAuth(dictionary_file=EXAMPLE / "credentials.txt"),
        }
    )


def _login(sessions: list[zenoh.Session], port: int, user: str, password: str) -> zenoh.Session:
    endpoints = [f"tcp/127.0.0.1:{port}"]
    s = open_client(client_config(endpoints, user, password), endpoints)
    sessions.append(s)
    return s


def test_operator_commands_viewer_only_reads_strangers_are_refused(
    sessions: list[zenoh.Session], port: int
) -> None:
    cfg = _example_config(port)
    robot = open_session(cfg)
    sessions.append(robot)
    operator = _login(sessions, port, "operator", read_password(EXAMPLE / "operator.password"))
    viewer = _login(sessions, port, "viewer", read_password(EXAMPLE / "viewer.password"))

    applied: list[OperatorCommand] = []

    def decide(cmd: OperatorCommand) -> Decision:
        applied.append(cmd)
        return Decision.accept()

    policy = GoalPolicy(workspace=Workspace(x_min=0, x_max=30, y_min=0, y_max=30))
    seen: list[int] = []
    sub = viewer.declare_subscriber("robot/robot1/state", lambda s: seen.append(len(s.payload.to_bytes())))
    with TelemetryPublisher(robot, cfg.robot_id) as pub, CommandServer(
        robot, cfg.robot_id, policy, decide, enabled=cfg.commands_enabled
    ):
        # The operator's command is accepted (retry while the queryable declaration propagates).
        assert wait_until(lambda: send_command(operator, "robot1", "stop", timeout=0.5) is not None)
        goal = send_command(operator, "robot1", "goal", {"x": 3.0, "y": 4.0})
        assert goal is not None and goal.status == "accepted"

        # The viewer receives telemetry, and can query the latest state ...
        def received() -> bool:
            if not seen:
                pub.publish("state", samples.state("robot1"))
            return bool(seen)

        assert wait_until(received)
        assert fetch_latest(viewer, "robot1", "state") is not None
        # ... but its commands are dropped by the access control: no reply, nothing applied.
        for name, body in (("goal", {"x": 1.0, "y": 1.0}), ("estop", {}), ("stop", {})):
            assert send_command(viewer, "robot1", name, body, timeout=1.0) is None
        # The operator still gets through afterwards (the refusal was the ACL, not a dead link).
        assert send_command(operator, "robot1", "resume").status == "accepted"
    sub.undeclare()
    assert [c.name for c in applied if c.name != "stop"] == ["goal", "resume"]


@pytest.mark.parametrize(
    ("user", "password"),
    [("viewer", "wrong-password"), ("operator", "change-me-viewer-91c2"), ("mallory", "anything")],
)
def test_bad_logins_are_refused(sessions: list[zenoh.Session], port: int, user: str, password: str) -> None:
    sessions.append(open_session(_example_config(port)))
    with pytest.raises(ZenohLinkError, match="are user and password right"):
        _login(sessions, port, user, password)


def test_no_login_is_refused(sessions: list[zenoh.Session], port: int) -> None:
    sessions.append(open_session(_example_config(port)))
    endpoints = [f"tcp/127.0.0.1:{port}"]
    with pytest.raises(ZenohLinkError):
        sessions.append(open_client(client_config(endpoints), endpoints))
