"""The test's window on robotd: a zenoh peer session on 127.0.0.1 that connects to robotd and
logs in as an operator (robotd's [zenoh.auth] and [zenoh.acl], as on a robot).

The session is opened before robotd starts and retries until robotd listens, so it sees robotd's
messages from its first seconds on (robotd's "ready" comes much later): it keeps everything under ``robot/<id>/**`` with
the time it arrived, and sends operator commands through robotd's real command path
(`robotd.service.zenoh_link.send_command`). Waits are bounds for a slow VM, not speed checks.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import zenoh

from robotd.service.messages import CommandReply
from robotd.service.zenoh_link import send_command


@dataclass(frozen=True)
class Received:
    topic: str  # the key after robot/<id>/, e.g. "state", "events", "sensors/ultrasonic"
    body: dict[str, Any]
    received_ns: int  # time.time_ns() when it arrived here


class ZenohWatch:
    """Peer session connecting to robotd's `endpoint` (tcp/127.0.0.1:PORT), logged in as `user`
    with `password` (robotd's [zenoh.auth]: the ACL lets its operators send commands), subscribed
    to robot/`robot_id`/**. It can be opened before robotd listens: a peer retries its connect
    endpoint (every 0.2 s, backing off to 1 s) until robotd is there. `lease` [s]: this session's
    zenoh lease, as robotd's: each side expires the other by the other's lease, so a robotd frozen
    longer than this session's lease may, as it resumes, close the link before it reads the
    keep-alives waiting in its socket (and lose what it publishes meanwhile: r41, r44)."""

    def __init__(self, robot_id: str, endpoint: str, user: str, password: str, lease: float = 10.0) -> None:
        self.robot_id = robot_id
        self.endpoint = endpoint
        conf = zenoh.Config()
        conf.insert_json5("mode", json.dumps("peer"))
        conf.insert_json5("listen/endpoints", "[]")
        conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
        # retry every 0.2 s, backing off to 1 s (zenoh's default: 1 s to 4 s), so that the session
        # is there within a second of robotd listening
        conf.insert_json5("connect/retry", json.dumps({"period_init_ms": 200, "period_max_ms": 1000,
                                                       "period_increase_factor": 2}))
        conf.insert_json5("scouting/multicast/enabled", "false")
        conf.insert_json5("transport/auth/usrpwd", json.dumps({"user": user, "password": password}))
        conf.insert_json5("transport/link/tx/lease", json.dumps(round(lease * 1000.0)))
        self._prefix = f"robot/{robot_id}/"
        self._messages: list[Received] = []
        self._cond = threading.Condition()
        self.undecodable = 0
        self.session = zenoh.open(conf)
        self._subscriber = self.session.declare_subscriber(f"robot/{robot_id}/**", self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        try:
            body = json.loads(sample.payload.to_bytes())
        except ValueError:
            with self._cond:
                self.undecodable += 1
            return
        with self._cond:
            self._messages.append(Received(key.removeprefix(self._prefix), body, time.time_ns()))
            self._cond.notify_all()

    def mark(self) -> int:
        """An index: messages from here on are newer than now."""
        with self._cond:
            return len(self._messages)

    def messages(self, topic: str, since: int = 0) -> list[dict[str, Any]]:
        with self._cond:
            return [m.body for m in self._messages[since:] if m.topic == topic]

    def events(self, kind: str | None = None, since: int = 0) -> list[dict[str, Any]]:
        return [e for e in self.messages("events", since) if kind is None or e.get("kind") == kind]

    def latest(self, topic: str) -> dict[str, Any] | None:
        found = self.messages(topic)
        return found[-1] if found else None

    def wait_for(self, topic: str, accept: Callable[[dict[str, Any]], bool], timeout: float, what: str,
                 since: int = 0) -> dict[str, Any]:
        """The first `topic` message from index `since` on that `accept`s; AssertionError after `timeout` [s]."""
        deadline = time.monotonic() + timeout
        index = since
        with self._cond:
            while True:
                while index < len(self._messages):
                    m = self._messages[index]
                    index += 1
                    if m.topic == topic and accept(m.body):
                        return m.body
                left = deadline - time.monotonic()
                if left <= 0:
                    raise AssertionError(f"not seen over zenoh within {timeout} s: {what}")
                self._cond.wait(left)

    def wait_robot_ready(self, timeout: float) -> Received:
        """robotd's `ready` event, or (when this session connected after it: a peer retries its
        connect endpoint with a backoff of up to 4 s) its first `state`, which robotd publishes
        only from its control loop, after READY. AssertionError after `timeout` [s]."""
        deadline = time.monotonic() + timeout
        index = 0
        with self._cond:
            while True:
                while index < len(self._messages):
                    m = self._messages[index]
                    index += 1
                    if m.topic == "state" or (m.topic == "events" and m.body.get("kind") == "ready"):
                        return m
                left = deadline - time.monotonic()
                if left <= 0:
                    raise AssertionError(f"robotd not ready over zenoh within {timeout} s (no ready event, no state)")
                self._cond.wait(left)

    def wait_for_event(self, kind: str, timeout: float, since: int = 0,
                       accept: Callable[[dict[str, Any]], bool] = lambda e: True) -> dict[str, Any]:
        return self.wait_for("events", lambda e: e.get("kind") == kind and accept(e), timeout, f"event {kind}", since)

    def command(self, name: str, payload: Mapping[str, Any] | None = None, timeout: float = 30.0) -> CommandReply:
        """Send cmd/`name`; the robot's reply (AssertionError when none came)."""
        reply = send_command(self.session, self.robot_id, name, payload, timeout=timeout)
        assert reply is not None, f"no reply to cmd/{name} within {timeout} s"
        return reply

    def close(self) -> None:
        self._subscriber.undeclare()
        self.session.close()


def component(health: Mapping[str, Any], name: str) -> dict[str, Any]:
    """One component of a HealthMsg by name (AssertionError naming the ones there are)."""
    for comp in health["components"]:
        if comp["name"] == name:
            return dict(comp)
    raise AssertionError(f"no component {name!r} in health: {[c['name'] for c in health['components']]}")
