"""robotctl against a real zenoh command server and telemetry publisher in this process."""

from __future__ import annotations

import asyncio
import io
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import matplotlib.image as mpimg
import pytest
import zenoh

from robotd import robotctl
from robotd.service.commands import Decision, GoalPolicy, OperatorCommand, Workspace
from robotd.service.recorder import Recorder
from robotd.service.zenoh_config import ZenohAcl, ZenohAuth, ZenohConfig
from robotd.service.zenoh_link import CommandServer, TelemetryPublisher, loop_handler, open_session, send_command

from . import samples
from .conftest import free_port, wait_until

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "zenoh"
POLICY = GoalPolicy(workspace=Workspace(x_min=0, x_max=30, y_min=0, y_max=30))


class _Robot:
    """A robot's zenoh side: session, telemetry publisher and command server."""

    def __init__(self, cfg: ZenohConfig) -> None:
        self.applied: list[OperatorCommand] = []
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self.thread.start()
        self.session = open_session(cfg)
        self.pub = TelemetryPublisher(self.session, cfg.robot_id)
        self.server = CommandServer(
            self.session, cfg.robot_id, POLICY, loop_handler(self.loop, self.decide), enabled=cfg.commands_enabled
        )

    def decide(self, cmd: OperatorCommand) -> Decision:
        self.applied.append(cmd)
        return Decision.accept()

    def close(self) -> None:
        self.server.close()
        self.pub.close()
        self.session.close()
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(5)
        self.loop.close()


@pytest.fixture
def robot(port: int) -> Iterator[_Robot]:
    r = _Robot(ZenohConfig(robot_id="r1", listen=[f"tcp/127.0.0.1:{port}"], commands_enabled=True))
    yield r
    r.close()


def _ctl(*argv: str) -> tuple[int, str]:
    out = io.StringIO()
    code = robotctl.main(list(argv), out=out)
    return code, out.getvalue()


def _wait_for_command_route(port: int) -> None:
    """The queryable declaration takes a moment to be routable; robotctl itself doesn't retry."""
    from robotd.service.zenoh_config import client_config
    from robotd.service.zenoh_link import open_client

    endpoints = [f"tcp/127.0.0.1:{port}"]
    s = open_client(client_config(endpoints), endpoints)
    try:
        assert wait_until(lambda: send_command(s, "r1", "stop", timeout=0.5) is not None)
    finally:
        s.close()


def test_goal_stop_resume_estop(robot: _Robot, port: int, capsys: pytest.CaptureFixture[str]) -> None:
    conn = ["--connect", f"tcp/127.0.0.1:{port}", "--robot-id", "r1"]
    _wait_for_command_route(port)
    code, out = _ctl("goal", "12.5", "3", "--yaw", "1.5", "--tolerance", "0.4", *conn)
    assert code == robotctl.EXIT_OK
    assert "goal: accepted" in out and "(12.50, 3.00) +-0.40 m" in out
    for name in ("stop", "estop", "resume"):
        code, out = _ctl(name, "--reason", "test", *conn)
        assert (code, out.split(":")[0]) == (robotctl.EXIT_OK, name)
    goals = [c.goal for c in robot.applied if c.name == "goal"]
    assert len(goals) == 1 and (goals[0].x, goals[0].y, goals[0].yaw, goals[0].tolerance) == (12.5, 3.0, 1.5, 0.4)
    assert [c.note for c in robot.applied[-3:]] == ["test"] * 3

    capsys.readouterr()
    code, _ = _ctl("goal", "-5", "3", *conn)
    assert code == robotctl.EXIT_REJECTED
    err = capsys.readouterr().err
    assert "goal: rejected" in err and "outside the workspace" in err


def test_status_prints_state_and_health(robot: _Robot, port: int) -> None:
    robot.pub.publish("state", samples.state("r1", x=4.25))
    robot.pub.publish("health", samples.health("r1"))
    assert robot.pub.flush()
    code, out = _ctl("status", "--connect", f"tcp/127.0.0.1:{port}", "--robot-id", "r1")
    assert code == robotctl.EXIT_OK
    assert "r1: navigating" in out and "x 4.25 m" in out
    assert "health: stale" in out and "ultrasonic/left" in out and "bad_checksum=2" in out


def test_status_without_telemetry_says_so(robot: _Robot, port: int, capsys: pytest.CaptureFixture[str]) -> None:
    code, _ = _ctl("status", "--connect", f"tcp/127.0.0.1:{port}", "--robot-id", "r1", "--timeout", "0.3")
    assert code == robotctl.EXIT_NO_ANSWER
    assert "no state from robot/r1 within 0.3 s" in capsys.readouterr().err


def test_watch_shows_live_state_until_its_duration(robot: _Robot, port: int) -> None:
    stop = threading.Event()

    def feed() -> None:
        k = 0
        while not stop.wait(0.05):
            robot.pub.publish("state", samples.state("r1", x=7.5, cycle=k, stamp_ns=time.time_ns()))
            k += 1

    t = threading.Thread(target=feed)
    t.start()
    try:
        code, out = _ctl("watch", "--connect", f"tcp/127.0.0.1:{port}", "--robot-id", "r1", "--duration", "1.0", "--refresh", "0.1")
    finally:
        stop.set()
        t.join()
    assert code == robotctl.EXIT_OK
    assert "x    7.50" in out and "health: no message yet" in out
    assert max(len(line) for line in out.splitlines()) <= robotctl.WATCH_WIDTH


def test_watch_screen_is_compact_and_shows_only_what_is_abnormal() -> None:
    now = 1_700_000_000_500_000_000
    state = samples.state("r1", x=12.345).model_dump(mode="json")
    state["reason"] = "a very long reason " * 10
    health = samples.health("r1").model_dump(mode="json")
    health["components"][0]["counters"] = {"updates": 500, "heartbeat_lost": 2, "bad_checksum": 0}
    ultra = samples.ultrasonic("r1").model_dump(mode="json")
    events = [samples.event("r1").model_dump(mode="json")] * 5
    lines = robotctl.format_watch(state, health, ultra, events, now)
    text = "\n".join(lines)
    assert all(len(line) <= 80 for line in lines), [len(line) for line in lines]
    first = health["components"][0]["name"]
    (line,) = [x for x in lines if x.startswith(f"  {first} ")]
    assert "heartbeat_lost=2" in line and "updates=" not in text and "bad_checksum=0" not in line
    assert text.count(samples.event("r1").kind + ":") == 3  # the last three events
    assert "range " in text and "x   12.35" in text
    assert "STALE" not in text
    stale = robotctl.format_watch(state, health, ultra, [], now + 5 * 10**9, stale_after=1.0)
    assert "STALE" in stale[0]
    coloured = robotctl.format_watch(state, health, ultra, [], now + 5 * 10**9, color=True)
    assert coloured[0].startswith("\x1b[31;1m") and coloured[0].endswith("\x1b[0m")
    assert robotctl.abnormal_counters({"updates": 3, "overruns": 1, "frames_dropped": 0}) == {"overruns": 1}


def test_connection_options_before_or_after_the_command(robot: _Robot, port: int) -> None:
    robot.pub.publish("state", samples.state("r1", x=3.25, stamp_ns=time.time_ns()))
    endpoint = f"tcp/127.0.0.1:{port}"
    before = _ctl("--connect", endpoint, "--robot-id", "r1", "status")
    after = _ctl("status", "--connect", endpoint, "--robot-id", "r1")
    mixed = _ctl("--robot-id", "nobody", "--timeout", "0.3", "status", "--connect", endpoint, "--robot-id", "r1")
    assert before[0] == after[0] == mixed[0] == robotctl.EXIT_OK
    assert "x 3.25 m" in before[1] and "x 3.25 m" in mixed[1]


def test_every_option_says_its_default() -> None:
    import argparse

    parser = robotctl.build_parser()
    subs = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    missing = []
    for name, sub in [("robotctl", parser), *subs.choices.items()]:
        for action in sub._actions:
            if not action.option_strings or action.help in (None, argparse.SUPPRESS):
                continue
            if isinstance(action, (argparse._HelpAction, argparse._VersionAction)):
                continue
            if "default" not in action.help and "required" not in action.help:
                missing.append(f"{name} {action.option_strings[-1]}")
    assert not missing, missing


def test_no_daemon_is_a_clear_error(capsys: pytest.CaptureFixture[str]) -> None:
    nobody = f"tcp/127.0.0.1:{free_port()}"
    for argv in (["status"], ["goal", "1", "2"], ["stop"], ["watch", "--duration", "0.2"]):
        code, _ = _ctl(*argv, "--connect", nobody)
        assert code == robotctl.EXIT_NO_ANSWER, argv
        err = capsys.readouterr().err
        assert "no zenoh peer or router accepted the connection on " + nobody in err


def test_a_session_but_no_command_server_times_out(sessions: list[zenoh.Session], port: int, capsys: pytest.CaptureFixture[str]) -> None:
    sessions.append(open_session(ZenohConfig(listen=[f"tcp/127.0.0.1:{port}"])))
    code, _ = _ctl("goal", "1", "2", "--connect", f"tcp/127.0.0.1:{port}", "--timeout", "0.3")
    assert code == robotctl.EXIT_NO_ANSWER
    assert "no reply from robot/robot1/cmd/goal within 0.3 s" in capsys.readouterr().err


def test_credentials_from_a_password_file(port: int, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = ZenohConfig(
        robot_id="r1",
        listen=[f"tcp/127.0.0.1:{port}"],
        commands_enabled=True,
        auth=ZenohAuth(dictionary_file=EXAMPLE / "credentials.txt"),
        acl=ZenohAcl(operators=["operator"]),
    )
    robot = _Robot(cfg)
    try:
        conn = ["--connect", f"tcp/127.0.0.1:{port}", "--robot-id", "r1", "--user", "operator"]
        assert wait_until(
            lambda: _ctl("stop", *conn, "--password-file", str(EXAMPLE / "operator.password"), "--timeout", "0.5")[0] == 0
        )
        code, _ = _ctl("goal", "1", "2", *conn[:4], "--user", "viewer", "--password-file", str(EXAMPLE / "viewer.password"), "--timeout", "0.5")
        assert code == robotctl.EXIT_NO_ANSWER  # the ACL drops the viewer's command
        code, _ = _ctl("stop", *conn, "--password", "wrong")
        assert code == robotctl.EXIT_NO_ANSWER
        assert "are user and password right" in capsys.readouterr().err
        code, _ = _ctl("stop", *conn)
        assert code == robotctl.EXIT_USAGE
    finally:
        robot.close()


def test_bad_arguments(capsys: pytest.CaptureFixture[str]) -> None:
    assert _ctl("goal", "nan", "1")[0] == robotctl.EXIT_USAGE
    with pytest.raises(SystemExit) as exc:
        robotctl.main(["goal", "1"])
    assert exc.value.code == 2
    with pytest.raises(SystemExit):
        robotctl.main(["status", "--robot-id", "a/b"])
    assert _ctl("status", "--connect", "localhost:7447")[0] == robotctl.EXIT_USAGE
    assert "not a zenoh endpoint" in capsys.readouterr().err


# --------------------------------------------------------------------------- plot
def _record_run(path: Path) -> None:
    """A short straight run past two obstacles, written by the recorder."""
    t0 = 1_700_000_000_000_000_000
    with Recorder(path, "r1") as rec:
        rec.record("obstacles", samples.obstacles("r1", stamp_ns=t0), t0)
        rec.record("plan", samples.plan("r1", stamp_ns=t0), t0)
        for k in range(50):
            st = samples.state("r1", x=1.0 + 0.1 * k, cycle=k, stamp_ns=t0)
            rec.record("state", st, st.stamp_ns)


def test_plot_draws_a_recorded_run(tmp_path: Path) -> None:
    mcap_path, png = tmp_path / "run.mcap", tmp_path / "run.png"
    _record_run(mcap_path)
    code, out = _ctl("plot", str(mcap_path), "-o", str(png), "--dpi", "50")
    assert code == robotctl.EXIT_OK
    assert "50 states over 4.9 s, 4.90 m driven, 2 obstacles, 1 global path(s)" in out
    img = mpimg.imread(png)
    assert img.shape[:2] == (400, 400)
    assert img[..., :3].std() > 0.05  # something was drawn


def test_plot_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    png = tmp_path / "x.png"
    assert _ctl("plot", str(tmp_path / "missing.mcap"), "-o", str(png))[0] == robotctl.EXIT_USAGE
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    assert _ctl("plot", str(junk), "-o", str(png))[0] == robotctl.EXIT_USAGE
    empty = tmp_path / "empty.mcap"
    Recorder(empty, "r1").close()
    assert _ctl("plot", str(empty), "-o", str(png))[0] == robotctl.EXIT_NO_ANSWER
    err = capsys.readouterr().err
    assert "no such file" in err and "not a readable MCAP recording" in err and "no state messages" in err
    assert not png.exists()
