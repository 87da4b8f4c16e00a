"""Recording telemetry to MCAP: robotd's JSON channels plus Foxglove well-known schemas.

One JSON channel per telemetry topic, named by its zenoh key ``robot/<robot_id>/<topic>``, with the
topic's JSON schema from ``messages`` (schema encoding ``jsonschema``, message encoding ``json``);
next to them (``foxglove=True``) the protobuf channels of ``robotd.telemetry.foxglove_msgs``
(``robot/<robot_id>/foxglove/tf``, ...), so that Foxglove's 3D and Log panels show the robot.
``log_time`` is when the message was published [ns since the epoch]; ``publish_time`` is the
message's own ``stamp_ns``. MCAP metadata records: ``robotd`` (version, robot id, start time),
``config`` (the resolved configuration as JSON) and ``robot_description`` (footprint, wheels,
sensor mounts), when given.

Crash safety: the open chunk is closed and written out at least every ``flush_interval`` seconds
(``Writer.flush``), so a daemon killed with SIGKILL leaves a file whose chunks up to the last flush
are complete; ``iter_recording`` reads such a file (no summary, no footer) up to its last whole
record.

``record`` writes to the file: call it off the asyncio loop, e.g. as a ``TelemetryPublisher`` sink
(it then runs in the publisher's worker thread). It validates each message against its topic's
model; bad messages are counted and dropped, never raised. ``RotatingRecorder`` starts a new file
by size and age and prunes old ones (the ``[recording]`` section); ``open_recorder`` picks one of
the two for the daemon.
"""

from __future__ import annotations

import json
import logging
import os
import struct
import threading
import time
from collections import Counter
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, make_reader
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer
from pydantic import BaseModel, ValidationError

from robotd import __version__

from .export_config import Compression, RecordingConfig
from .messages import SCHEMA_VERSION, TELEMETRY, json_schema, now_ns, telemetry_key, valid_robot_id

if TYPE_CHECKING:
    from robotd.telemetry.foxglove_msgs import Footprint

    from .config import DaemonConfig

log = logging.getLogger(__name__)

PROFILE = ""  # no MCAP well-known profile fits JSON + protobuf telemetry; Foxglove reads it without one
LIBRARY = f"robotd {__version__}"
MCAP_MAGIC = b"\x89MCAP0\r\n"
_COMPRESSION = {Compression.ZSTD: CompressionType.ZSTD, Compression.LZ4: CompressionType.LZ4,
                Compression.NONE: CompressionType.NONE}


class Recorder:
    """Writes telemetry of one robot to an MCAP file at ``path`` (created or truncated).

    chunk_size: a chunk is closed past this many bytes [bytes]; flush_interval: and at least this
    often [s] (what a crash can lose); fsync: fsync at each flush; foxglove: also write the
    Foxglove channels, with ``footprint`` the robot body; metadata: MCAP metadata records
    (name -> string map) written first.
    """

    def __init__(
        self,
        path: str | Path,
        robot_id: str,
        *,
        chunk_size: int = 256 * 1024,
        flush_interval: float = 0.5,
        fsync: bool = False,
        compression: Compression = Compression.ZSTD,
        foxglove: bool = True,
        footprint: Footprint | None = None,
        metadata: Mapping[str, Mapping[str, str]] | None = None,
    ) -> None:
        if not valid_robot_id(robot_id):
            raise ValueError(f"robot_id {robot_id!r} is not a plain key chunk")
        self.path = Path(path)
        self.robot_id = robot_id
        self.flush_interval = float(flush_interval)
        self.fsync = fsync
        self._file: IO[bytes] = open(self.path, "wb")  # noqa: SIM115 (closed by close())
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=_COMPRESSION[Compression(compression)])
        self._writer.start(profile=PROFILE, library=LIBRARY)
        self.started_monotonic = time.monotonic()
        self._last_flush = self.started_monotonic
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self._sequence: Counter[str] = Counter()
        self._lock = threading.Lock()
        self._closed = False
        self.counters: Counter[str] = Counter()
        self._foxglove = None
        if foxglove:
            from robotd.telemetry.foxglove_msgs import Footprint as _Footprint
            from robotd.telemetry.foxglove_msgs import FoxgloveEncoder

            self._foxglove = FoxgloveEncoder(footprint or _Footprint())
        for name, data in (metadata or {}).items():
            self._writer.add_metadata(name, {str(k): str(v) for k, v in data.items()})
        self._writer.flush()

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

    def _foxglove_channel(self, name: str, schema: Any) -> int:
        from robotd.telemetry.foxglove_msgs import foxglove_topic

        key = "foxglove/" + name
        channel = self._channels.get(key)
        if channel is None:
            schema_id = self._schemas.get(schema.name)
            if schema_id is None:
                schema_id = self._writer.register_schema(name=schema.name, encoding=schema.encoding,
                                                         data=bytes(schema.data))
                self._schemas[schema.name] = schema_id
            channel = self._writer.register_channel(
                topic=foxglove_topic(self.robot_id, name), message_encoding=MessageEncoding.Protobuf,
                schema_id=schema_id, metadata={"robot_id": self.robot_id},
            )
            self._channels[key] = channel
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
        derived = []
        if self._foxglove is not None:
            try:
                derived = self._foxglove.encode(topic, msg.model_dump())
            except Exception as exc:  # an encoder bug must not cost the JSON recording
                self._drop("foxglove_errors", f"{topic}: foxglove encoding failed: {exc}")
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
                for fg in derived:
                    fg_channel = self._foxglove_channel(fg.name, fg.schema)
                    self._sequence["foxglove/" + fg.name] += 1
                    self._writer.add_message(channel_id=fg_channel, log_time=log_time, data=fg.encode(),
                                             publish_time=fg.stamp_ns, sequence=self._sequence["foxglove/" + fg.name])
                self._maybe_flush()
            except OSError as exc:  # disk full, file gone: the run goes on without a recording
                return self._drop("write_errors", f"writing {self.path}: {exc}")
            self.counters["recorded"] += 1
        return True

    def camera(self, jpeg: bytes, stamp_ns: int) -> bool:
        """Write one camera JPEG as ``foxglove.CompressedImage`` on ``robot/<id>/foxglove/camera``."""
        from robotd.telemetry.foxglove_msgs import FoxgloveMessage, camera_image

        fg = FoxgloveMessage("camera", camera_image(jpeg, stamp_ns), int(stamp_ns))
        with self._lock:
            if self._closed:
                return self._drop("closed", "recorder is closed")
            try:
                channel = self._foxglove_channel("camera", fg.schema)
                self._sequence["foxglove/camera"] += 1
                self._writer.add_message(channel_id=channel, log_time=now_ns(), data=fg.encode(),
                                         publish_time=fg.stamp_ns, sequence=self._sequence["foxglove/camera"])
                self._maybe_flush()
            except OSError as exc:
                return self._drop("write_errors", f"writing {self.path}: {exc}")
            self.counters["camera"] += 1
        return True

    def _maybe_flush(self) -> None:
        now = time.monotonic()
        if now - self._last_flush >= self.flush_interval:
            self._last_flush = now
            self._writer.flush()
            if self.fsync:
                os.fsync(self._file.fileno())

    def size(self) -> int:
        """Bytes written to the file so far (the open chunk not included)."""
        with self._lock:
            return 0 if self._closed else self._file.tell()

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

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class RotatingRecorder:
    """Records into ``<dir>/<prefix>-<robot_id>-<UTC start>.mcap`` files, a new one by size and age.

    After each rotation the oldest files of this prefix and robot beyond ``keep_files`` or
    ``max_total_size`` are deleted (never the one being written). Same ``record``/``close`` as
    ``Recorder``; ``clock`` gives seconds (monotonic) and ``wall`` the UTC start time of a file.
    """

    def __init__(
        self,
        cfg: RecordingConfig,
        robot_id: str,
        *,
        footprint: Footprint | None = None,
        metadata: Mapping[str, Mapping[str, str]] | None = None,
        clock: Any = time.monotonic,
        wall: Any = None,
    ) -> None:
        self.cfg = cfg
        self.robot_id = robot_id
        self.dir = Path(cfg.dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        self._footprint = footprint
        self._metadata = dict(metadata or {})
        self._clock = clock
        self._wall = wall or (lambda: datetime.now(UTC))
        self._lock = threading.Lock()
        self.counters: Counter[str] = Counter()
        self.files: list[Path] = []
        self._current = self._open()

    def _name(self) -> Path:
        stamp = self._wall().strftime("%Y%m%dT%H%M%S.%fZ")
        return self.dir / f"{self.cfg.prefix}-{self.robot_id}-{stamp}.mcap"

    def _open(self) -> Recorder:
        path = self._name()
        rec = Recorder(
            path, self.robot_id, flush_interval=self.cfg.flush_interval, fsync=self.cfg.fsync,
            compression=self.cfg.compression, foxglove=self.cfg.foxglove, footprint=self._footprint,
            metadata=self._metadata,
        )
        self._opened_at = self._clock()
        self.files.append(path)
        log.info("recording to %s", path)
        return rec

    @property
    def path(self) -> Path:
        return self._current.path

    def record(self, topic: str, message: Mapping[str, Any] | BaseModel, log_time_ns: int | None = None) -> bool:
        with self._lock:
            rec = self._current
            if rec.size() >= self.cfg.max_file_size or self._clock() - self._opened_at >= self.cfg.max_file_duration:
                try:
                    rec = self._rotate()
                except OSError as exc:
                    self.counters["rotate_errors"] += 1
                    log.warning("cannot start a new recording in %s: %s", self.dir, exc)
        return rec.record(topic, message, log_time_ns)

    def _rotate(self) -> Recorder:
        old = self._current
        self._current = self._open()
        old.close()
        self.counters.update(old.counters)
        self.counters["files"] += 1
        self.prune()
        return self._current

    def prune(self) -> list[Path]:
        """Delete the oldest finished files beyond the limits; returns what was deleted."""
        pattern = f"{self.cfg.prefix}-{self.robot_id}-*.mcap"
        files = sorted(self.dir.glob(pattern))  # the UTC stamp in the name sorts by age
        current = self._current.path
        sizes = {}
        for f in files:
            try:
                sizes[f] = f.stat().st_size
            except OSError:
                sizes[f] = 0
        deleted: list[Path] = []
        total = sum(sizes.values())
        for f in files:
            if f == current:
                continue
            if len(files) - len(deleted) <= self.cfg.keep_files and total <= self.cfg.max_total_size:
                break
            try:
                f.unlink()
            except OSError as exc:
                log.warning("cannot delete old recording %s: %s", f, exc)
                continue
            deleted.append(f)
            total -= sizes[f]
            log.info("deleted old recording %s", f)
        return deleted

    def camera(self, jpeg: bytes, stamp_ns: int) -> bool:
        with self._lock:
            rec = self._current
        return rec.camera(jpeg, stamp_ns)

    def close(self) -> None:
        with self._lock:
            self._current.close()
            self.counters.update(self._current.counters)


def recording_metadata(cfg: DaemonConfig) -> dict[str, dict[str, str]]:
    """MCAP metadata of a daemon run: version, the resolved configuration, the robot description."""
    robot = cfg.planning.robot
    description = {
        "footprint_length_m": repr(robot.length),
        "footprint_width_m": repr(robot.width),
        "wheel_radius_m": repr(robot.wheel_radius),
        "track_width_m": repr(robot.track_width),
        "max_speed_mps": repr(robot.v_max),
        "ultrasonic_sensors": json.dumps([s.model_dump(mode="json") for s in cfg.ultrasonic.sensors]),
        "camera_model": cfg.camera.model.model_dump_json(),
        "frames": "odom -> base_link (REP-105); obstacles and paths in odom",
    }
    return {
        "robotd": {"version": __version__, "robot_id": cfg.robot_id,
                   "started_utc": datetime.now(UTC).isoformat(), "schema_version": str(SCHEMA_VERSION)},
        "config": {"json": cfg.model_dump_json()},
        "robot_description": description,
    }


def open_recorder(record: str | Path | None, cfg: DaemonConfig) -> Recorder | RotatingRecorder | None:
    """The daemon's recorder: ``--record FILE`` (one file), else ``[recording]`` when enabled, else None."""
    from robotd.telemetry.foxglove_msgs import Footprint as _Footprint

    robot = cfg.planning.robot
    footprint = _Footprint(length=robot.length, width=robot.width)
    rc = cfg.recording
    metadata = recording_metadata(cfg)
    if record is not None:
        return Recorder(record, cfg.robot_id, flush_interval=rc.flush_interval, fsync=rc.fsync,
                        compression=rc.compression, foxglove=rc.foxglove, footprint=footprint, metadata=metadata)
    if rc.enabled:
        return RotatingRecorder(rc, cfg.robot_id, footprint=footprint, metadata=metadata)
    return None


@dataclass(frozen=True)
class RecordedMessage:
    """One message read back: key ``robot/<id>/<topic>``, the topic, the JSON object, log time [ns]."""

    key: str
    topic: str
    message: dict[str, Any]
    log_time_ns: int


def _raw_messages(f: IO[bytes]) -> Iterator[tuple[Any, Any]]:
    """(channel, message) of a file; a file without summary (a crashed writer) is read to its last whole record."""
    try:
        reader = make_reader(f)
        summary = reader.get_summary()
    except (McapError, EOFError, OSError, ValueError):
        summary = None
    if summary is not None:
        for _schema, channel, message in reader.iter_messages(log_time_order=True):
            yield channel, message
        return
    f.seek(0)
    if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
        raise ValueError("not an MCAP file (no MCAP magic at the start)")
    f.seek(0)
    pending = []
    try:
        for _schema, channel, message in NonSeekingReader(f, validate_crcs=True).iter_messages(log_time_order=False):
            pending.append((channel, message))
    except (McapError, EOFError, ValueError, KeyError, AssertionError, struct.error):
        pass  # truncated at the end: keep every whole record before it
    pending.sort(key=lambda cm: cm[1].log_time)
    yield from pending


@dataclass(frozen=True)
class Recovery:
    """What ``recover_recording`` copied: messages, channels, metadata records; complete: the source had its summary."""

    messages: int
    channels: int
    metadata: int
    complete: bool


def recover_recording(src: str | Path, dst: str | Path) -> Recovery:
    """Rewrite a recording cut short (daemon killed) as a complete, indexed MCAP file at ``dst``.

    Every whole record of ``src`` up to the cut is copied (schemas, channels, messages in file
    order, metadata); ``dst`` gets a summary and index, so every MCAP reader opens it.
    """
    from mcap.records import Channel, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader

    counts = Counter[str]()
    complete = False
    with open(src, "rb") as f, open(dst, "wb") as out:
        if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise ValueError(f"{src}: not an MCAP file (no MCAP magic at the start)")
        f.seek(0)
        writer = Writer(out, compression=CompressionType.ZSTD)
        writer.start(profile=PROFILE, library=LIBRARY)
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        try:
            for record in StreamReader(f, validate_crcs=True).records:
                if isinstance(record, Schema) and record.id not in schemas:
                    schemas[record.id] = writer.register_schema(record.name, record.encoding, record.data)
                elif isinstance(record, Channel) and record.id not in channels:
                    channels[record.id] = writer.register_channel(
                        record.topic, record.message_encoding, schemas.get(record.schema_id, 0), record.metadata)
                elif isinstance(record, Message) and record.channel_id in channels:
                    writer.add_message(channels[record.channel_id], record.log_time, record.data, record.publish_time,
                                       record.sequence)
                    counts["messages"] += 1
                elif isinstance(record, Metadata):
                    writer.add_metadata(record.name, dict(record.metadata))
                    counts["metadata"] += 1
            complete = True
        except (McapError, EOFError, ValueError, KeyError, AssertionError, struct.error):
            pass  # the cut: everything before it is copied
        writer.finish()
    return Recovery(counts["messages"], len(channels), counts["metadata"], complete)


def iter_recording(path: str | Path, topics: Iterable[str] | None = None) -> Iterator[RecordedMessage]:
    """Messages of an MCAP recording in log-time order; ``topics`` filters by topic name (e.g. state).

    Channels that are not robotd telemetry JSON are skipped. A recording cut short (the daemon was
    killed) is read up to its last complete chunk.
    """
    wanted = None if topics is None else set(topics)
    with open(path, "rb") as f:
        for channel, message in _raw_messages(f):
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
