"""Running the real daemon for tests: in-process on the simulated robot, with a zenoh observer.

`RunningDaemon` runs `Daemon.run()` on its own asyncio loop in a background thread (the daemon
is the real one: SimRig on a python-can virtual bus, pty sensors, zenoh on 127.0.0.1 with a
free port), and a zenoh client session in the test thread subscribes to the robot's telemetry
and sends commands through the real command path. Waits are bounds, never assertions on time.
"""

from __future__ import annotations

import asyncio
import json
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import zenoh

from robotd.service.config import DaemonConfig, parse_config
from robotd.service.daemon import Daemon
from robotd.service.messages import CommandReply
from robotd.service.zenoh_config import client_config
from robotd.service.zenoh_link import open_client, send_command
from tests.service.conftest import wait_until

#: a short empty corridor: long enough to keep driving while faults are switched
CORRIDOR = """
name = "test_corridor"
description = "an empty 24 m x 6 m field for fault tests"
world = { width = 24.0, height = 6.0 }
start = { x = 1.5, y = 3.0, yaw = 0.0 }
goal = { x = 22.0, y = 3.0, tolerance = 0.3 }
time_limit = 120.0
"""

#: a short field with one obstacle on the straight line to the goal
SHORT_FIELD = """
name = "test_short_field"
description = "a 9 m x 6 m field, one round obstacle between start and goal"
world = { width = 9.0, height = 6.0 }
start = { x = 1.2, y = 3.0, yaw = 0.0 }
goal = { x = 7.5, y = 3.0, tolerance = 0.3 }
time_limit = 60.0

[[obstacles]]
shape = "circle"
center = [4.3, 3.1]
radius = 0.5
"""


def scenario_file(tmp_path: Path, text: str, name: str = "scenario.toml") -> str:
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def sim_config(scenario: str, port: int, **sections: Any) -> DaemonConfig:
    """A sim config on 127.0.0.1:port; sections are merged over the defaults (one level deep)."""
    data: dict[str, Any] = {
        "robot_id": "testbot",
        "sim": {"enabled": True, "scenario": scenario, "camera_fps": 5.0},
        "camera": {"enabled": False},
        "zenoh": {"listen": [f"tcp/127.0.0.1:{port}"], "commands_enabled": True},
        "control": {"sensor_startup_timeout": 3.0},
    }
    for key, value in sections.items():
        if isinstance(value, dict) and isinstance(data.get(key), dict):
            data[key] = {**data[key], **value}
        else:
            data[key] = value
    return parse_config(data, "test")


class Observer:
    """A zenoh client subscribed to robot/<id>/**: keeps every message by topic."""

    def __init__(self, port: int, robot_id: str) -> None:
        endpoints = [f"tcp/127.0.0.1:{port}"]
        self.robot_id = robot_id
        self.session = open_client(client_config(endpoints), endpoints)
        self._lock = threading.Lock()
        self.messages: dict[str, list[dict[str, Any]]] = {}
        self._sub = self.session.declare_subscriber(f"robot/{robot_id}/**", self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        topic = str(sample.key_expr).split("/", 2)[2]
        try:
            msg = json.loads(sample.payload.to_bytes())
        except ValueError:
            msg = {"unparsable": True}
        with self._lock:
            self.messages.setdefault(topic, []).append(msg)

    def of(self, topic: str) -> list[dict[str, Any]]:
        with self._lock:
            return list(self.messages.get(topic, []))

    def latest(self, topic: str) -> dict[str, Any] | None:
        msgs = self.of(topic)
        return msgs[-1] if msgs else None

    def events(self, kind: str | None = None) -> list[dict[str, Any]]:
        return [e for e in self.of("events") if kind is None or e.get("kind") == kind]

    def command(self, name: str, payload: dict[str, Any] | None = None) -> CommandReply | None:
        return send_command(self.session, self.robot_id, name, payload, timeout=5.0)

    def close(self) -> None:
        self._sub.undeclare()
        self.session.close()


class RunningDaemon:
    """`with RunningDaemon(cfg) as rd:` — the daemon running in a thread until the block ends."""

    def __init__(self, config: DaemonConfig, *, start_timeout: float = 30.0, **daemon_kwargs: Any) -> None:
        self.config = config
        self._kwargs = daemon_kwargs
        self._start_timeout = start_timeout
        self.daemon: Daemon | None = None
        self.loop: asyncio.AbstractEventLoop | None = None
        self.error: BaseException | None = None
        self.finished = threading.Event()
        self._thread = threading.Thread(target=self._main, name="test-daemon", daemon=True)

    def _main(self) -> None:
        async def go() -> None:
            self.loop = asyncio.get_running_loop()
            self.daemon = Daemon(self.config, **self._kwargs)
            await self.daemon.run()

        try:
            asyncio.run(go())
        except BaseException as exc:  # surfaced by the test through `error`
            self.error = exc
        finally:
            self.finished.set()

    def __enter__(self) -> RunningDaemon:
        self._thread.start()
        ok = wait_until(lambda: self.finished.is_set() or (self.daemon is not None and self.daemon.ready.is_set()),
                        self._start_timeout)
        if self.error is not None:
            raise RuntimeError(f"daemon failed to start: {self.error!r}") from self.error
        assert ok and not self.finished.is_set(), "daemon did not become ready"
        return self

    def call(self, fn: Callable[[], Any]) -> None:
        """Run fn on the daemon's loop (e.g. to change its state from the test thread)."""
        assert self.loop is not None
        self.loop.call_soon_threadsafe(fn)

    def stop(self, timeout: float = 20.0) -> None:
        if self.loop is not None and self.daemon is not None and not self.finished.is_set():
            self.loop.call_soon_threadsafe(self.daemon.request_stop, "test")
        self.finished.wait(timeout)
        self._thread.join(1.0)

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def rig(self) -> Any:
        assert self.daemon is not None
        assert self.daemon.sim is not None
        return self.daemon.sim.rig


def wait_for(condition: Callable[[], bool], timeout: float = 30.0) -> bool:
    """wait_until with a longer default bound (the machine is shared)."""
    return wait_until(condition, timeout, poll=0.05)


def moving(observer: Observer) -> bool:
    s = observer.latest("state")
    return s is not None and s["velocity"]["v"] > 0.15


def now_s() -> float:
    return time.monotonic()
