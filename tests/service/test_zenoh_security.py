"""The shipped example (examples/zenoh): user/password login and the access-control policy.

The robot runs exactly the example's [zenoh] section, with only the listen endpoint moved to a
free port on 127.0.0.1 and the credentials file taken from the repository.
"""

from __future__ import annotations

import json
import tomllib
from collections.abc import Callable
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


def test_no_user_can_publish_on_the_robots_keys_or_answer_its_queries(
    sessions: list[zenoh.Session], port: int
) -> None:
    """Fake telemetry and fake command replies from any logged-in user (viewer or operator) are
    dropped by the robot's access control: only the robot's own data reaches the others."""
    cfg = _example_config(port)
    robot = open_session(cfg)
    sessions.append(robot)
    operator = _login(sessions, port, "operator", read_password(EXAMPLE / "operator.password"))
    viewer = _login(sessions, port, "viewer", read_password(EXAMPLE / "viewer.password"))

    policy = GoalPolicy(workspace=Workspace(x_min=0, x_max=30, y_min=0, y_max=30))
    got: dict[str, list[bytes]] = {"operator": [], "viewer": []}
    subs = [
        operator.declare_subscriber("robot/robot1/**", lambda s: got["operator"].append(s.payload.to_bytes())),
        viewer.declare_subscriber("robot/robot1/**", lambda s: got["viewer"].append(s.payload.to_bytes())),
    ]
    asked: dict[str, list[str]] = {"operator": [], "viewer": []}

    def fake(who: str) -> Callable[[zenoh.Query], None]:
        def answer(query: zenoh.Query) -> None:
            asked[who].append(str(query.key_expr))
            query.reply(query.key_expr, b'{"status": "accepted", "reason": "fake"}')

        return answer

    fakes = [viewer.declare_queryable(k, fake("viewer"))
             for k in ("robot/robot1/cmd/estop", "robot/robot1/cmd/goal", "robot/robot1/state")]
    fakes.append(operator.declare_queryable("robot/robot1/state", fake("operator")))
    with TelemetryPublisher(robot, cfg.robot_id) as pub, CommandServer(
        robot, cfg.robot_id, policy, lambda c: Decision.accept(), enabled=True
    ):
        def robot_heard() -> bool:
            pub.publish("state", samples.state("robot1"))
            return bool(got["operator"]) and bool(got["viewer"])

        assert wait_until(robot_heard)
        for who, s in (("viewer", viewer), ("operator", operator)):
            s.put("robot/robot1/state", b'{"fake": "' + who.encode() + b'"}')
            s.put("robot/robot1/events", b'{"fake": "' + who.encode() + b'"}')
            s.delete("robot/robot1/state")
        # positive control: the robot's telemetry keeps arriving after the fakes were sent
        n = len(got["operator"]), len(got["viewer"])
        assert wait_until(lambda: robot_heard() and len(got["operator"]) > n[0] + 5 and len(got["viewer"]) > n[1] + 5)
        for who in got:  # (a session's own puts reach its own subscribers locally: not the ACL's business)
            others = [p for p in got[who] if b"fake" in p and who.encode() not in p]
            assert not others, f"{who} received another user's fake telemetry: {others}"

        # commands: every reply is the robot's (the fake queryables never see the query)
        assert wait_until(lambda: send_command(operator, "robot1", "stop", timeout=0.5) is not None)
        for name in ("estop", "goal"):
            body = b'{"x": 1.0, "y": 1.0}' if name == "goal" else b"{}"
            replies = [r.ok.payload.to_bytes() for r in operator.get(f"robot/robot1/cmd/{name}", payload=body, timeout=2.0)
                       if r.ok is not None]
            assert replies and not [r for r in replies if b"fake" in r], replies
        latest = fetch_latest(operator, "robot1", "state")
        assert latest is not None and latest["robot_id"] == "robot1"
        assert not asked["viewer"], f"the operator's queries reached the viewer's queryables: {asked['viewer']}"
        asked["operator"].clear()  # (a session's own queryable answers its own queries locally)
        latest = fetch_latest(viewer, "robot1", "state")
        assert latest is not None and latest["robot_id"] == "robot1"
        assert not asked["operator"], f"the viewer's query reached the operator's queryable: {asked['operator']}"

    for q in fakes:
        q.undeclare()
    for sub in subs:
        sub.undeclare()


# --------------------------------------------------------------------------- start-up policy
_WS = {"x_min": 0.0, "x_max": 20.0, "y_min": 0.0, "y_max": 20.0}


def _toml(value: object) -> str:
    """A TOML value (inline tables) for the small tables of these tests."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    assert isinstance(value, dict)
    return "{ " + ", ".join(f"{k} = {_toml(v)}" for k, v in value.items()) + " }"


@pytest.mark.parametrize(
    ("sections", "reason"),
    [
        ({"zenoh": {"commands_enabled": True}}, "needs zenoh.auth.dictionary_file and zenoh.acl.operators"),
        ({"zenoh": {"commands_enabled": True, "listen": ["tcp/0.0.0.0:7447"]}, "sim": {"enabled": True}},
         "only the in-process simulator on 127.0.0.1"),
        ({"zenoh": {"commands_enabled": True, "connect": ["tcp/127.0.0.1:7999"]}, "sim": {"enabled": True}},
         "connected to tcp/127.0.0.1:7999"),
        ({"zenoh": {"commands_enabled": True, "auth": {"dictionary_file": str(EXAMPLE / "credentials.txt")}}},
         "zenoh.acl.operators"),
        ({"zenoh": {"commands_enabled": True, "auth": {"dictionary_file": str(EXAMPLE / "credentials.txt")},
                    "acl": {"operators": []}}}, "zenoh.acl.operators"),
        ({"zenoh": {"commands_enabled": True, "mode": "client", "routers": ["tcp/10.0.0.1:7447"]}}, "router_acl"),
    ],
)
def test_commands_without_login_and_acl_are_refused_outside_the_local_simulator(
    tmp_path: Path, sections: dict, reason: str, capsys: pytest.CaptureFixture[str]
) -> None:
    from robotd.service.main import main

    data = {"workspace": _WS, **sections}
    path = tmp_path / "robotd.toml"
    path.write_text("\n".join(f"{k} = {_toml(v)}" for k, v in data.items()) + "\n")
    assert main(["--config", str(path)]) == 2
    err = capsys.readouterr().err
    assert reason in err, err


@pytest.mark.parametrize(
    "sections",
    [
        {"zenoh": {"commands_enabled": False, "listen": ["tcp/0.0.0.0:7447"]}},
        {"zenoh": {"commands_enabled": True, "listen": ["tcp/0.0.0.0:7447"],
                   "auth": {"dictionary_file": str(EXAMPLE / "credentials.txt")}, "acl": {"operators": ["operator"]}}},
        {"zenoh": {"commands_enabled": True, "listen": ["tcp/127.0.0.1:7447", "tcp/[::1]:7447"]}, "sim": {"enabled": True}},
        {"zenoh": {"commands_enabled": True, "mode": "client", "routers": ["tcp/10.0.0.1:7447"], "router_acl": True,
                   "auth": {"user": "robot1", "password_file": str(EXAMPLE / "operator.password")}}},
    ],
)
def test_secured_or_local_simulator_configurations_are_accepted(sections: dict) -> None:
    from robotd.service.config import parse_config

    data = {**sections}
    if not data.get("sim", {}).get("enabled"):
        data["workspace"] = _WS
    parse_config(data)


def test_the_real_daemon_with_the_examples_security_serves_operators_only(
    tmp_path: Path, sessions: list[zenoh.Session], port: int
) -> None:
    """The daemon on the twin with the example's [zenoh] section: the operator's e-stop holds, the
    viewer's resume never reaches the daemon, and there is no `insecure` warning."""
    from tests.service.daemon_support import CORRIDOR, RunningDaemon, scenario_file, sim_config, wait_for

    section = tomllib.loads((EXAMPLE / "robotd-zenoh.toml").read_text())["zenoh"]
    section.update(listen=[f"tcp/127.0.0.1:{port}"], auth={"dictionary_file": str(EXAMPLE / "credentials.txt")})
    cfg = sim_config(scenario_file(tmp_path, CORRIDOR), port, zenoh=section, robot_id="robot1")
    with RunningDaemon(cfg) as rd:
        operator = _login(sessions, port, "operator", read_password(EXAMPLE / "operator.password"))
        viewer = _login(sessions, port, "viewer", read_password(EXAMPLE / "viewer.password"))
        assert wait_for(lambda: send_command(operator, "robot1", "estop", {"reason": "acl test"}, timeout=1.0) is not None)
        assert rd.daemon is not None and wait_for(lambda: rd.daemon.motors is not None and rd.daemon.motors.estopped)
        assert send_command(viewer, "robot1", "resume", timeout=1.0) is None
        assert rd.daemon.safety_state.latched
        reply = send_command(operator, "robot1", "resume")
        assert reply is not None and reply.status == "accepted"
        assert wait_for(lambda: not rd.daemon.safety_state.latched)
    assert rd.error is None


def test_the_local_simulator_warns_that_it_is_open(tmp_path: Path, port: int, caplog: pytest.LogCaptureFixture) -> None:
    from tests.service.daemon_support import CORRIDOR, RunningDaemon, scenario_file, sim_config

    cfg = sim_config(scenario_file(tmp_path, CORRIDOR), port)
    with caplog.at_level("WARNING", logger="robotd"), RunningDaemon(cfg):
        pass
    assert any("event insecure" in r.getMessage() and "without login or access control" in r.getMessage()
               for r in caplog.records)
