"""A live Foxglove WebSocket server for robotd telemetry (``robotctl foxglove``, or ``[foxglove]`` in the daemon).

``FoxgloveBridge`` takes robotd telemetry messages (topic, JSON object) and logs them on a
``foxglove-sdk`` context: each robotd topic as a JSON channel with its JSON schema (the same
channels as a recording), plus the Foxglove well-known schema channels of ``foxglove_msgs``. A
``foxglove.WebSocketServer`` on that context serves them to Foxglove (``ws://HOST:PORT``, protocol
``foxglove.sdk.v1``, the Foxglove WebSocket protocol). ``serve_zenoh`` feeds a bridge from a zenoh subscription on
``robot/<id>/**`` (off the robot: the daemon's loop never waits on Foxglove clients).
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections import Counter
from collections.abc import Callable, Mapping
from typing import Any

import foxglove
from foxglove.channels import (
    CompressedImageChannel,
    FrameTransformsChannel,
    LogChannel,
    PosesInFrameChannel,
    SceneUpdateChannel,
)

from robotd.service.messages import TELEMETRY, json_schema, telemetry_key

from .foxglove_msgs import Footprint, FoxgloveEncoder, foxglove_topic

log = logging.getLogger(__name__)

_TYPED_CHANNELS: dict[str, Callable[..., Any]] = {
    "tf": FrameTransformsChannel,
    "footprint": SceneUpdateChannel,
    "obstacles": SceneUpdateChannel,
    "local_trajectory": SceneUpdateChannel,
    "global_path": PosesInFrameChannel,
    "log": LogChannel,
    "camera": CompressedImageChannel,
}


class FoxgloveBridge:
    """robotd telemetry -> channels of one foxglove-sdk ``Context`` (thread-safe ``handle``)."""

    def __init__(self, robot_id: str, *, footprint: Footprint | None = None, context: Any = None) -> None:
        self.robot_id = robot_id
        self.context = context if context is not None else foxglove.Context()
        self._encoder = FoxgloveEncoder(footprint or Footprint())
        self._json: dict[str, Any] = {}
        self._typed: dict[str, Any] = {}
        self._lock = threading.Lock()
        self.counters: Counter[str] = Counter()
        # declare every channel up front: a client sees the whole list on connecting
        for topic in TELEMETRY:
            self._json_channel(topic)
        for name in _TYPED_CHANNELS:
            self._typed_channel(name)

    def _json_channel(self, topic: str) -> Any:
        ch = self._json.get(topic)
        if ch is None:
            model = TELEMETRY[topic]
            schema = foxglove.Schema(name=f"robotd.{model.__name__}", encoding="jsonschema",
                                     data=json.dumps(json_schema(model)).encode())
            ch = foxglove.Channel(telemetry_key(self.robot_id, topic), schema=schema, message_encoding="json",
                                  context=self.context)
            self._json[topic] = ch
        return ch

    def _typed_channel(self, name: str) -> Any:
        ch = self._typed.get(name)
        if ch is None:
            ch = _TYPED_CHANNELS[name](foxglove_topic(self.robot_id, name), context=self.context)
            self._typed[name] = ch
        return ch

    def handle(self, topic: str, message: Mapping[str, Any], log_time_ns: int | None = None) -> None:
        """Log one telemetry message (and what follows from it); unknown topics and bad messages are counted."""
        if topic not in TELEMETRY:
            self.counters["unknown_topic"] += 1
            return
        log_time = time.time_ns() if log_time_ns is None else int(log_time_ns)
        with self._lock:
            try:
                self._json_channel(topic).log(json.dumps(message).encode(), log_time=log_time)
                for fg in self._encoder.encode(topic, message):
                    self._typed_channel(fg.name).log(fg.message, log_time=log_time)
            except (KeyError, TypeError, ValueError) as exc:
                self.counters["invalid"] += 1
                if self.counters["invalid"] <= 10:
                    log.warning("foxglove: %s message not shown: %s", topic, exc)
                return
            self.counters["logged"] += 1

    def camera(self, jpeg: bytes, stamp_ns: int) -> None:
        """Log one camera JPEG frame (call at a low rate)."""
        from .foxglove_msgs import camera_image

        with self._lock:
            self._typed_channel("camera").log(camera_image(jpeg, stamp_ns), log_time=stamp_ns)

    def sink(self, topic: str, message: Mapping[str, Any], log_time_ns: int) -> None:
        """A ``TelemetryPublisher`` sink (the daemon's ``[foxglove]``)."""
        self.handle(topic, message, log_time_ns)


def start_server(bridge: FoxgloveBridge, host: str = "127.0.0.1", port: int = 8765) -> Any:
    """A Foxglove WebSocket server on ``bridge``'s context (port 0: any free port; ``.port`` tells)."""
    return foxglove.start_server(name=f"robotd {bridge.robot_id}", host=host, port=port, context=bridge.context)


def zenoh_subscriber(session: Any, bridge: FoxgloveBridge) -> Any:
    """Subscribe ``robot/<id>/**`` and feed each JSON telemetry sample to ``bridge``."""
    prefix = f"robot/{bridge.robot_id}/"

    def on_sample(sample: Any) -> None:
        key = str(sample.key_expr)
        topic = key[len(prefix):] if key.startswith(prefix) else ""
        if topic not in TELEMETRY:
            return
        try:
            body = json.loads(sample.payload.to_bytes())
        except ValueError:
            bridge.counters["unparsable"] += 1
            return
        if isinstance(body, dict):
            bridge.handle(topic, body)

    return session.declare_subscriber(prefix + "**", on_sample)


__all__ = ["DaemonServer", "FoxgloveBridge", "open_daemon_server", "start_server", "zenoh_subscriber"]


class DaemonServer:
    """The daemon's ``[foxglove]`` server: a bridge fed by the telemetry publisher, and its WebSocket server."""

    def __init__(self, robot_id: str, host: str, port: int, footprint: Footprint | None = None) -> None:
        self.bridge = FoxgloveBridge(robot_id, footprint=footprint)
        self.server = start_server(self.bridge, host, port)
        log.info("foxglove: serving robot/%s on ws://%s:%d", robot_id, host, self.server.port)

    def sink(self, topic: str, message: Mapping[str, Any], log_time_ns: int) -> None:
        self.bridge.handle(topic, message, log_time_ns)

    def close(self) -> None:
        self.server.stop()


def open_daemon_server(cfg: Any) -> DaemonServer | None:
    """``[foxglove]`` of a ``DaemonConfig``: a running server, or None when disabled."""
    if not cfg.foxglove.enabled:
        return None
    robot = cfg.planning.robot
    return DaemonServer(cfg.robot_id, cfg.foxglove.host, cfg.foxglove.port, Footprint(robot.length, robot.width))
