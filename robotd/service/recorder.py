"""Recording telemetry to MCAP (JSON messages with JSON schemas), the format Foxglove opens.

One channel per telemetry topic, named by its zenoh key ``robot/<robot_id>/<topic>``, with the
topic's JSON schema from ``messages`` (schema encoding ``jsonschema``, message encoding ``json``).
``log_time`` is when the message was published [ns since the epoch]; ``publish_time`` is the
message's own ``stamp_ns``.

``record`` writes to the file: call it off the asyncio loop, e.g. as a ``TelemetryPublisher`` sink
(it then runs in the publisher's worker thread). It validates each message against its topic's
model; bad messages are counted and dropped, never raised.
"""

from __future__ import annotations

import json
import logging
import threading
from collections import Counter
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from mcap.reader import make_reader
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import Writer
from pydantic import BaseModel, ValidationError

from .messages import SCHEMA_VERSION, TELEMETRY, json_schema, now_ns, telemetry_key, valid_robot_id

log = logging.getLogger(__name__)

PROFILE = ""  # no MCAP well-known profile fits JSON telemetry; Foxglove reads it without one
LIBRARY = "robotd"


class Recorder:
    """Writes telemetry of one robot to an MCAP file at ``path`` (created or truncated)."""

    def __init__(self, path: str | Path, robot_id: str, *, chunk_size: int = 256 * 1024) -> None:
        if not valid_robot_id(robot_id):
            raise ValueError(f"robot_id {robot_id!r} is not a plain key chunk")
        self.path = Path(path)
        self.robot_id = robot_id
        self._file: IO[bytes] = open(self.path, "wb")
        self._writer = Writer(self._file, chunk_size=chunk_size)
        self._writer.start(profile=PROFILE, library=LIBRARY)
        self._channels: dict[str, int] = {}
        self._sequence: Counter[str] = Counter()
        self._lock = threading.Lock()
        self._closed = False
        self.counters: Counter[str] = Counter()

    def _channel(self, topic: str) -> int:
        channel = self._channels.get(topic)
        if channel is None:
            model = TELEMETRY[topic]
            schema_id = self._writer.register_schema(
                name=f"robotd.{model.__name__}",
                encoding=SchemaEncoding.JSONSchema,
                data=json.dumps(json_schema(model)).encode(),
            )
            channel = self._writer.register_channel(
                topic=telemetry_key(self.robot_id, topic),
                message_encoding=MessageEncoding.JSON,
                schema_id=schema_id,
                metadata={"robot_id": self.robot_id, "schema_version": str(SCHEMA_VERSION)},
            )
            self._channels[topic] = channel
        return channel

    def record(
        self, topic: str, message: Mapping[str, Any] | BaseModel, log_time_ns: int | None = None
    ) -> bool:
        """Write one message of ``topic`` (a key of ``messages.TELEMETRY``); False if dropped."""
        model = TELEMETRY.get(topic)
        if model is None:
            return self._drop("unknown_topic", f"unknown topic {topic!r}")
        try:
            msg = message if isinstance(message, model) else model.model_validate(
                message.model_dump() if isinstance(message, BaseModel) else message
            )
        except (ValidationError, TypeError, ValueError) as exc:
            return self._drop("invalid", f"{topic}: {exc}".replace("\n", " "))
        if msg.robot_id != self.robot_id:
            return self._drop("wrong_robot", f"{topic}: robot_id {msg.robot_id!r} is not {self.robot_id!r}")
        data = msg.model_dump_json().encode()
        log_time = now_ns() if log_time_ns is None else int(log_time_ns)
        with self._lock:
            if self._closed:
                return self._drop("closed", "recorder is closed")
            try:
                channel = self._channel(topic)
                self._sequence[topic] += 1
                self._writer.add_message(
                    channel_id=channel,
                    log_time=log_time,
                    data=data,
                    publish_time=msg.stamp_ns,
                    sequence=self._sequence[topic],
                )
            except OSError as exc:  # disk full, file gone: the run goes on without a recording
                return self._drop("write_errors", f"writing {self.path}: {exc}")
            self.counters["recorded"] += 1
        return True

    def _drop(self, key: str, reason: str) -> bool:
        self.counters[key] += 1
        if self.counters[key] <= 10:
            log.warning("recorder dropped a message: %s", reason)
        return False

    def close(self) -> None:
        """Finish the file (summary and index). Idempotent."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                self._writer.finish()
            finally:
                self._file.close()

    def __enter__(self) -> "Recorder":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass(frozen=True)
class RecordedMessage:
    """One message read back: key ``robot/<id>/<topic>``, the topic, the JSON object, log time [ns]."""

    key: str
    topic: str
    message: dict[str, Any]
    log_time_ns: int


def iter_recording(path: str | Path, topics: Iterable[str] | None = None) -> Iterator[RecordedMessage]:
    """Messages of an MCAP recording in log-time order; ``topics`` filters by topic name (e.g. state).

    Channels that are not robotd telemetry JSON are skipped.
    """
    wanted = None if topics is None else set(topics)
    with open(path, "rb") as f:
        reader = make_reader(f)
        for _schema, channel, message in reader.iter_messages(log_time_order=True):
            if channel.message_encoding != MessageEncoding.JSON:
                continue
            parts = channel.topic.split("/", 2)
            if len(parts) != 3 or parts[0] != "robot":
                continue
            topic = parts[2]
            if wanted is not None and topic not in wanted:
                continue
            try:
                body = json.loads(message.data)
            except ValueError:
                continue
            yield RecordedMessage(channel.topic, topic, body, message.log_time)
