"""Telemetry publisher and command server against real zenoh sessions on 127.0.0.1."""

from __future__ import annotations

import asyncio
import json
import threading
from collections.abc import Iterator
from concurrent.futures import Future
from pathlib import Path

import pytest
import zenoh

from robotd.service import messages as m
from robotd.service.commands import Decision, GoalPolicy, OperatorCommand, Workspace
from robotd.service.recorder import Recorder, iter_recording
from robotd.service.zenoh_config import ZenohConfig, client_config, router_config
from robotd.service.zenoh_link import (
    CommandServer,
    TelemetryPublisher,
    ZenohLinkError,
    fetch_latest,
    loop_handler,
    open_client,
    open_session,
    send_command,
)

from . import samples
from .conftest import free_port, wait_until

POLICY = GoalPolicy(workspace=Workspace(x_min=0, x_max=30, y_min=0, y_max=30))


def _robot(sessions: list[zenoh.Session], port: int, **kw: object) -> zenoh.Session:
    s = open_session(ZenohConfig(listen=[f"tcp/127.0.0.1:{port}"], **kw))
    sessions.append(s)
    return s


def _client(sessions: list[zenoh.Session], port: int, user: str | None = None, password: str | None = None) -> zenoh.Session:
    endpoints = [f"tcp/127.0.0.1:{port}"]
    s = open_client(client_config(endpoints, user, password), endpoints)
    sessions.append(s)
    return s


class _Inbox:
    """Collects samples of a subscriber: key -> list of (payload dict, encoding)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.by_key: dict[str, list[tuple[dict, str]]] = {}

    def __call__(self, sample: zenoh.Sample) -> None:
        with self.lock:
            self.by_key.setdefault(str(sample.key_expr), []).append(
                (json.loads(sample.payload.to_bytes()), str(sample.encoding))
            )

    def keys(self) -> set[str]:
        with self.lock:
            return set(self.by_key)


def _publish_until_seen(pub: TelemetryPublisher, inbox: _Inbox, topic: str, msg: object) -> bool:
    """Publish until the subscriber has the key (declarations take a moment to propagate)."""
    key = m.telemetry_key(pub.robot_id, topic)

    def seen() -> bool:
        if key in inbox.keys():  # noqa: SIM118 - _Inbox is not a dict; keys() is a snapshot under its lock
            return True
        pub.publish(topic, msg)
        return False

    return wait_until(seen, timeout=5.0, poll=0.05)


# --------------------------------------------------------------------------- telemetry
def test_telemetry_arrives_on_its_keys_with_its_schema(sessions: list[zenoh.Session], port: int) -> None:
    robot = _robot(sessions, port)
    viewer = _client(sessions, port)
    inbox = _Inbox()
    sub = viewer.declare_subscriber("robot/r1/**", inbox)
    with TelemetryPublisher(robot, "r1") as pub:
        for topic, msg in samples.all_topics("r1").items():
            assert _publish_until_seen(pub, inbox, topic, msg), topic
        assert pub.flush()
    sub.undeclare()
    assert inbox.keys() == {f"robot/r1/{t}" for t in m.TELEMETRY}
    for topic, model in m.TELEMETRY.items():
        body, encoding = inbox.by_key[f"robot/r1/{topic}"][-1]
        assert encoding == "application/json"
        assert body["schema_version"] == m.SCHEMA_VERSION
        assert model.model_validate(body) == samples.all_topics("r1")[topic]


def test_a_burst_of_events_arrives_whole(sessions: list[zenoh.Session], port: int) -> None:
    # robotd resuming after a stall publishes its events in a burst; with zenoh's default congestion
    # control (DROP) a put that finds the batch queue exhausted is lost (zenoh's own publisher here:
    # 17757 of 20000 puts arrived with DROP, 20000 with BLOCK). Events wait for the link instead;
    # with DROP for events this burst lost events in 3 of 3 runs here.
    robot = _robot(sessions, port)
    viewer = _client(sessions, port)
    inbox = _Inbox()
    sub = viewer.declare_subscriber("robot/r1/events", inbox)
    n = 20000
    with TelemetryPublisher(robot, "r1", queue_size=n + 100, serve_latest=False) as pub:
        assert _publish_until_seen(pub, inbox, "events", samples.event("r1", stamp_ns=1))
        assert pub.flush()
        with inbox.lock:
            inbox.by_key.clear()
        for k in range(n):
            assert pub.publish("events", samples.event("r1", stamp_ns=2 + k).model_copy(update={"message": "x" * 1000}))
        assert pub.flush(timeout=30.0)
        assert wait_until(lambda: len(inbox.by_key.get("robot/r1/events", [])) >= n, timeout=10.0)
    sub.undeclare()
    stamps = [body["stamp_ns"] for body, _ in inbox.by_key["robot/r1/events"]]
    assert sorted(stamps) == list(range(2, 2 + n))


def test_dicts_are_validated_and_bad_messages_are_counted_not_raised(
    sessions: list[zenoh.Session], port: int
) -> None:
    robot = _robot(sessions, port)
    viewer = _client(sessions, port)
    inbox = _Inbox()
    sub = viewer.declare_subscriber("robot/r1/state", inbox)
    good = samples.state("r1").model_dump(mode="json")
    with TelemetryPublisher(robot, "r1") as pub:
        assert _publish_until_seen(pub, inbox, "state", good)
        assert pub.flush()  # the retries above may still be queued
        before = pub.stats()["published"]
        nan_pose = {**good, "pose": {**good["pose"], "x": float("nan")}}
        assert pub.publish("state", nan_pose)  # queued; dropped by the worker
        assert pub.publish("state", samples.state("other"))
        assert pub.publish("state", samples.plan("r1"))
        assert pub.publish("no/such/topic", good)
        assert pub.publish("state", {**good, "cycle": 99})
        assert pub.flush()
        stats = pub.stats()
        # still subscribed while waiting: a put flushed here may reach the subscriber a little later
        assert wait_until(lambda: inbox.by_key["robot/r1/state"][-1][0]["cycle"] == 99)
    sub.undeclare()
    assert stats["invalid"] == 4
    assert stats["published"] == before + 1
    assert all(_is_the_good_state(b) for b, _ in inbox.by_key["robot/r1/state"])


def _is_the_good_state(body: dict) -> bool:
    return body["robot_id"] == "r1" and body["pose"]["x"] == 1.0


def test_publish_never_blocks_a_full_queue_drops_and_counts(sessions: list[zenoh.Session], port: int) -> None:
    robot = _robot(sessions, port)
    entered, release = threading.Event(), threading.Event()

    def slow_sink(topic: str, message: dict, log_time_ns: int) -> None:
        entered.set()
        release.wait(10)

    pub = TelemetryPublisher(robot, "r1", queue_size=1, sinks=[slow_sink], serve_latest=False)
    try:
        assert pub.publish("state", samples.state("r1"))
        assert entered.wait(5)  # the worker is now stuck in the sink
        assert pub.publish("state", samples.state("r1", cycle=1))  # fills the queue
        assert not pub.publish("state", samples.state("r1", cycle=2))
        assert pub.stats()["dropped_queue_full"] == 1
    finally:
        release.set()
        pub.close()
    assert not pub.publish("state", samples.state("r1"))
    assert pub.stats()["dropped_closed"] == 1


def test_latest_values_answer_queries(sessions: list[zenoh.Session], port: int) -> None:
    robot = _robot(sessions, port)
    viewer = _client(sessions, port)
    with TelemetryPublisher(robot, "r1") as pub:
        assert fetch_latest(viewer, "r1", "state", timeout=0.5) is None  # nothing published yet
        pub.publish("state", samples.state("r1", cycle=3))
        pub.publish("state", samples.state("r1", cycle=4))
        pub.publish("health", samples.health("r1"))
        assert pub.flush()
        state = fetch_latest(viewer, "r1", "state")
        health = fetch_latest(viewer, "r1", "health")
    assert state is not None and state["cycle"] == 4
    assert health is not None and health["overall"] == "stale"


def test_a_recorder_as_sink_records_what_was_published(
    sessions: list[zenoh.Session], port: int, tmp_path: Path
) -> None:
    robot = _robot(sessions, port)
    with Recorder(tmp_path / "run.mcap", "r1") as rec, TelemetryPublisher(robot, "r1", sinks=[rec.record]) as pub:
        for k in range(5):
            pub.publish("state", samples.state("r1", cycle=k))
        pub.publish("plan", samples.plan("r1"))
        assert pub.flush()
    got = list(iter_recording(tmp_path / "run.mcap"))
    assert [r.topic for r in got] == ["state"] * 5 + ["plan"]
    assert [r.message["cycle"] for r in got[:5]] == [0, 1, 2, 3, 4]


# --------------------------------------------------------------------------- commands
@pytest.fixture
def loop() -> Iterator[asyncio.AbstractEventLoop]:
    """An asyncio loop running in its own thread, like the daemon's."""
    lp = asyncio.new_event_loop()
    t = threading.Thread(target=lp.run_forever, daemon=True)
    t.start()
    yield lp
    lp.call_soon_threadsafe(lp.stop)
    t.join(5)
    lp.close()


class _Daemon:
    """Stands in for the daemon's decision: records commands, rejects goals while 'estopped'."""

    def __init__(self) -> None:
        self.applied: list[OperatorCommand] = []
        self.threads: set[str] = set()
        self.estopped = False

    def decide(self, cmd: OperatorCommand) -> Decision:
        self.threads.add(threading.current_thread().name)
        if cmd.name == "goal" and self.estopped:
            return Decision.reject("e-stop latched: send cmd/resume first")
        self.estopped = {"estop": True, "resume": False}.get(cmd.name, self.estopped)
        self.applied.append(cmd)
        return Decision.accept()


def _raw_command(session: zenoh.Session, key: str, payload: bytes) -> m.CommandReply | None:
    for reply in session.get(key, payload=payload, timeout=2.0):
        if reply.ok is not None:
            return m.CommandReply.model_validate_json(reply.ok.payload.to_bytes())
    return None


def test_commands_reach_the_daemon_loop_and_bad_ones_never_do(
    sessions: list[zenoh.Session], port: int, loop: asyncio.AbstractEventLoop
) -> None:
    robot = _robot(sessions, port)
    operator = _client(sessions, port)
    daemon = _Daemon()
    replies: list[m.CommandReply] = []
    with CommandServer(robot, "r1", POLICY, loop_handler(loop, daemon.decide), enabled=True, on_reply=replies.append) as srv:
        assert wait_until(lambda: send_command(operator, "r1", "stop", timeout=0.5) is not None)
        ok = send_command(operator, "r1", "goal", {"x": 10.0, "y": 12.0, "yaw": 1.0})
        assert ok is not None and ok.status == "accepted" and ok.robot_id == "r1" and ok.command == "goal"
        assert ok.goal is not None and (ok.goal.x, ok.goal.y, ok.goal.yaw, ok.goal.tolerance) == (10.0, 12.0, 1.0, 0.3)
        bad = {
            b'{"x": NaN, "y": 1}': "'x' must be a finite number",
            b'{"x": Infinity, "y": 1}': "'x' must be a finite number",
            b'{"x": 31, "y": 1}': "outside the workspace",
            b'{"x": 1,': "malformed JSON",
            b'{"x": 1}': "missing field 'y'",
        }
        for payload, reason in bad.items():
            reply = _raw_command(operator, "robot/r1/cmd/goal", payload)
            assert reply is not None and reply.status == "rejected", payload
            assert reason in reply.reason
        unknown = _raw_command(operator, "robot/r1/cmd/selfdestruct", b"{}")
        assert unknown is not None and unknown.status == "rejected" and "unknown command" in unknown.reason
        # The daemon's own decision comes back.
        assert send_command(operator, "r1", "estop").status == "accepted"
        latched = send_command(operator, "r1", "goal", {"x": 1.0, "y": 1.0})
        assert latched.status == "rejected" and "e-stop latched" in latched.reason
        assert send_command(operator, "r1", "resume").status == "accepted"
        stats = srv.stats()
    assert [c.name for c in daemon.applied if c.name != "stop"] == ["goal", "estop", "resume"]
    assert daemon.threads and all(not name.startswith("commands-") for name in daemon.threads)
    assert stats["invalid"] == 6 and stats["rejected"] == 7
    assert replies[-1].command == "resume"


def test_disabled_commands_are_refused_and_never_reach_the_daemon(
    sessions: list[zenoh.Session], port: int
) -> None:
    robot = _robot(sessions, port)
    operator = _client(sessions, port)
    called: list[OperatorCommand] = []

    def handler(cmd: OperatorCommand) -> Decision:
        called.append(cmd)
        return Decision.accept()

    with CommandServer(robot, "r1", POLICY, handler, enabled=False):
        assert wait_until(lambda: send_command(operator, "r1", "stop", timeout=0.5) is not None)
        reply = send_command(operator, "r1", "goal", {"x": 1.0, "y": 1.0})
    assert reply is not None and reply.status == "rejected" and "commands are disabled" in reply.reason
    assert called == []


def test_no_command_server_means_no_reply(sessions: list[zenoh.Session], port: int) -> None:
    _robot(sessions, port)
    operator = _client(sessions, port)
    assert send_command(operator, "r1", "goal", {"x": 1.0, "y": 1.0}, timeout=0.5) is None


def test_a_late_decision_is_rejected_and_never_applied(
    sessions: list[zenoh.Session], port: int, loop: asyncio.AbstractEventLoop
) -> None:
    robot = _robot(sessions, port)
    operator = _client(sessions, port)
    daemon = _Daemon()
    blocked, unblock = threading.Event(), threading.Event()

    with CommandServer(robot, "r1", POLICY, loop_handler(loop, daemon.decide), enabled=True, timeout=0.2) as srv:
        assert wait_until(lambda: send_command(operator, "r1", "stop", timeout=0.5) is not None)
        loop.call_soon_threadsafe(lambda: (blocked.set(), unblock.wait(10)))  # the loop stalls
        assert blocked.wait(5)
        reply = send_command(operator, "r1", "goal", {"x": 5.0, "y": 5.0})
        unblock.set()
        # Once the loop runs again, a fresh command goes through; the stale one was cancelled.
        after = send_command(operator, "r1", "stop")
        stats = srv.stats()
    assert reply is not None and reply.status == "rejected" and "did not decide within 0.2 s" in reply.reason
    assert after is not None and after.status == "accepted"
    assert "goal" not in [c.name for c in daemon.applied]  # the cancelled goal never ran
    assert daemon.applied[-1].name == "stop"
    assert stats["timeouts"] == 1


def test_handler_failures_become_rejections(sessions: list[zenoh.Session], port: int) -> None:
    robot = _robot(sessions, port)
    operator = _client(sessions, port)

    def broken(cmd: OperatorCommand) -> Decision:
        if cmd.name == "stop":
            raise RuntimeError("boom")
        if cmd.name == "resume":
            failed: Future[Decision] = Future()
            failed.set_exception(KeyError("x"))
            return failed
        return "yes"  # type: ignore[return-value]

    with CommandServer(robot, "r1", POLICY, broken, enabled=True):
        assert wait_until(lambda: send_command(operator, "r1", "stop", timeout=0.5) is not None)
        stop = send_command(operator, "r1", "stop")
        resume = send_command(operator, "r1", "resume")
        goal = send_command(operator, "r1", "goal", {"x": 1.0, "y": 1.0})
    assert stop.status == "rejected" and "internal error in the daemon: RuntimeError" in stop.reason
    assert resume.status == "rejected" and "KeyError" in resume.reason
    assert goal.status == "rejected" and "not a Decision" in goal.reason


# --------------------------------------------------------------------------- topologies
def test_peer_mode_is_the_default_and_a_client_reaches_it(sessions: list[zenoh.Session], port: int) -> None:
    assert ZenohConfig().mode == "peer"
    robot = _robot(sessions, port)
    viewer = _client(sessions, port)
    # The client sees the robot as a peer, not as a router.
    assert wait_until(lambda: str(robot.info.zid()) in {str(z) for z in viewer.info.peers_zid()})
    assert str(robot.info.zid()) not in {str(z) for z in viewer.info.routers_zid()}
    inbox = _Inbox()
    viewer.declare_subscriber("robot/r1/state", inbox)
    with TelemetryPublisher(robot, "r1") as pub:
        assert _publish_until_seen(pub, inbox, "state", samples.state("r1"))


def test_two_robots_in_client_mode_through_one_router(sessions: list[zenoh.Session], port: int) -> None:
    endpoint = f"tcp/127.0.0.1:{port}"
    router = zenoh.open(router_config([endpoint]))
    sessions.append(router)
    robots = []
    for rid in ("alpha", "bravo"):
        s = open_session(ZenohConfig(mode="client", robot_id=rid, routers=[endpoint]))
        sessions.append(s)
        robots.append(TelemetryPublisher(s, rid))
    fleet = _client(sessions, port)
    inbox = _Inbox()
    sub = fleet.declare_subscriber("robot/*/state", inbox)
    try:
        for pub in robots:
            assert _publish_until_seen(pub, inbox, "state", samples.state(pub.robot_id)), pub.robot_id
    finally:
        for pub in robots:
            pub.close()
        sub.undeclare()
    assert inbox.keys() == {"robot/alpha/state", "robot/bravo/state"}
    assert {b["robot_id"] for k in inbox.keys() for b, _ in inbox.by_key[k]} == {"alpha", "bravo"}  # noqa: SIM118 - _Inbox is not a dict


def test_no_router_is_a_clear_error(port: int) -> None:
    with pytest.raises(ZenohLinkError, match="cannot open the zenoh client session"):
        open_session(ZenohConfig(mode="client", routers=[f"tcp/127.0.0.1:{free_port()}"]))
    endpoints = [f"tcp/127.0.0.1:{port}"]
    with pytest.raises(ZenohLinkError, match="is robotd running"):
        open_client(client_config(endpoints), endpoints)
