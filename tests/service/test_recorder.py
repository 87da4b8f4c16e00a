"""MCAP recording: one channel per topic with its JSON schema, Foxglove channels, metadata, rotation, crash safety."""

from __future__ import annotations

import json
import math
from collections import Counter
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader
from pydantic import ValidationError

import robotd
from robotd.service import messages as m
from robotd.service.export_config import MIB, Compression, RecordingConfig
from robotd.service.recorder import Recorder, RotatingRecorder, iter_recording, open_recorder, recover_recording
from robotd.telemetry.foxglove_msgs import OUTLINE_POINTS, Footprint

from . import samples
from .protobuf_decode import decode

REPO = Path(__file__).resolve().parents[2]

T0 = 1_700_000_000_000_000_000


def test_every_topic_gets_a_channel_with_its_json_schema(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    msgs = samples.all_topics("r1")
    with Recorder(path, "r1", foxglove=False) as rec:
        for k in range(3):
            for i, (topic, msg) in enumerate(msgs.items()):
                assert rec.record(topic, msg.model_dump(mode="json"), T0 + k * 100_000_000 + i)
    assert rec.counters["recorded"] == 3 * len(msgs)

    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None
        channels = {c.topic: c for c in summary.channels.values()}
        assert set(channels) == {f"robot/r1/{t}" for t in m.TELEMETRY}
        for topic, model in m.TELEMETRY.items():
            ch = channels[f"robot/r1/{topic}"]
            schema = summary.schemas[ch.schema_id]
            assert ch.message_encoding == "json"
            assert schema.encoding == "jsonschema"
            assert schema.name == f"robotd.{model.__name__}"
            assert json.loads(schema.data) == model.model_json_schema()
            assert ch.metadata == {"robot_id": "r1", "schema_version": "1"}
        assert summary.statistics is not None and summary.statistics.message_count == 18
        read = [(c.topic, msg.log_time, msg.publish_time, json.loads(msg.data)) for _, c, msg in reader.iter_messages()]
    assert [t for t, *_ in read[:6]] == [f"robot/r1/{t}" for t in m.TELEMETRY]
    assert [lt for _, lt, _, _ in read] == sorted(lt for _, lt, _, _ in read)
    for topic, _log_time, publish_time, body in read:
        short = topic.removeprefix("robot/r1/")
        assert m.TELEMETRY[short].model_validate(body) == msgs[short]
        assert publish_time == body["stamp_ns"]


def test_bad_messages_are_dropped_and_counted(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    good = samples.state("r1").model_dump(mode="json")
    with Recorder(path, "r1") as rec:
        assert rec.record("state", good, T0)
        assert not rec.record("state", {**good, "pose": {"x": float("nan"), "y": 0.0, "yaw": 0.0}}, T0)
        assert not rec.record("state", {**good, "mode": "flying"}, T0)
        assert not rec.record("state", samples.state("someone-else"), T0)
        assert not rec.record("nope", good, T0)
        assert rec.record("state", samples.state("r1", cycle=1), T0 + 1)  # models are accepted too
    assert not rec.record("state", good, T0 + 2)
    assert dict(rec.counters) == {"recorded": 2, "invalid": 2, "wrong_robot": 1, "unknown_topic": 1, "closed": 1}
    assert [r.message["cycle"] for r in iter_recording(path)] == [0, 1]
    rec.close()  # idempotent


def test_iter_recording_filters_by_topic(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    with Recorder(path, "r1") as rec:
        rec.record("plan", samples.plan("r1"), T0)
        rec.record("state", samples.state("r1"), T0 + 1)
        rec.record("obstacles", samples.obstacles("r1"), T0 + 2)
    got = list(iter_recording(path, topics=["state", "obstacles"]))
    assert [(g.topic, g.key, g.log_time_ns) for g in got] == [
        ("state", "robot/r1/state", T0 + 1),
        ("obstacles", "robot/r1/obstacles", T0 + 2),
    ]


def test_bad_robot_id_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="robot_id"):
        Recorder(tmp_path / "x.mcap", "a/b")


# --------------------------------------------------------------------------- Foxglove channels and metadata
FOXGLOVE_SCHEMAS = {
    "tf": "foxglove.FrameTransforms",
    "footprint": "foxglove.SceneUpdate",
    "obstacles": "foxglove.SceneUpdate",
    "local_trajectory": "foxglove.SceneUpdate",
    "global_path": "foxglove.PosesInFrame",
    "log": "foxglove.Log",
}


def _read_all(path: Path) -> tuple[Any, list[tuple[Any, Any, Any]]]:
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        return summary, list(reader.iter_messages())


def test_foxglove_channels_decode_with_their_embedded_schemas(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    with Recorder(path, "r1", footprint=Footprint(length=0.75, width=0.4)) as rec:
        for topic, msg in samples.all_topics("r1").items():
            assert rec.record(topic, msg, T0)
    summary, messages = _read_all(path)
    topics = {c.topic: c for c in summary.channels.values()}
    for name, schema_name in FOXGLOVE_SCHEMAS.items():
        ch = topics[f"robot/r1/foxglove/{name}"]
        assert ch.message_encoding == "protobuf"
        assert summary.schemas[ch.schema_id].name == schema_name
        assert summary.schemas[ch.schema_id].encoding == "protobuf"
    decoded = {
        c.topic.rsplit("/", 1)[-1]: decode(s.name, s.data, msg.data)
        for s, c, msg in messages if c.message_encoding == "protobuf"
    }
    state = samples.state("r1")
    tf = decoded["tf"]["transforms"][0]
    assert (tf["parentFrameId"], tf["childFrameId"]) == ("odom", "base_link")
    assert tf["translation"]["x"] == pytest.approx(state.pose.x)
    assert 2 * math.atan2(tf["rotation"]["z"], tf["rotation"]["w"]) == pytest.approx(state.pose.yaw)
    cube = decoded["footprint"]["entities"][0]["cubes"][0]["size"]
    assert (cube["x"], cube["y"]) == (pytest.approx(0.75), pytest.approx(0.4))
    lines = decoded["obstacles"]["entities"][0]["lines"]
    assert len(lines) == len(samples.obstacles("r1").obstacles) and len(lines[0]["points"]) == OUTLINE_POINTS
    o = samples.obstacles("r1").obstacles[0]
    xs = [pt.get("x", 0.0) for pt in lines[0]["points"]]
    assert max(xs) == pytest.approx(o.x + o.h1, abs=1e-6) or abs(o.yaw) > 0  # outline spans the semi-axis
    plan = samples.plan("r1")
    poses = decoded["global_path"]["poses"]
    assert [(p["position"].get("x", 0.0), p["position"].get("y", 0.0)) for p in poses] == [tuple(w) for w in plan.global_path]
    assert decoded["log"]["message"].startswith(samples.event("r1").kind)
    assert decoded["local_trajectory"]["entities"][0]["frameId"] == "odom"


def test_transforms_follow_every_state_and_the_footprint_once_a_second(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    with Recorder(path, "r1") as rec:
        for k in range(25):  # 2.5 s of 10 Hz states
            msg = samples.state("r1", cycle=k).model_copy(update={"stamp_ns": T0 + k * 100_000_000})
            rec.record("state", msg, T0 + k * 100_000_000)
    _summary, messages = _read_all(path)
    counts = Counter(c.topic for _s, c, _m in messages)
    assert counts["robot/r1/foxglove/tf"] == 25 and counts["robot/r1/state"] == 25
    assert counts["robot/r1/foxglove/footprint"] == 3  # t = 0, 1.0, 2.0 s


def test_metadata_records_version_config_and_robot_description(tmp_path: Path) -> None:
    from robotd.service.config import load_config

    cfg = load_config(REPO / "config.toml")
    path = tmp_path / "run.mcap"
    rec = open_recorder(path, cfg)
    assert isinstance(rec, Recorder)
    rec.record("state", samples.state(cfg.robot_id), T0)
    rec.close()
    with open(path, "rb") as f:
        reader = make_reader(f)
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    assert meta["robotd"]["version"] == robotd.__version__
    assert meta["robotd"]["robot_id"] == cfg.robot_id
    assert json.loads(meta["config"]["json"]) == json.loads(cfg.model_dump_json())
    desc = meta["robot_description"]
    assert float(desc["footprint_length_m"]) == cfg.planning.robot.length
    assert len(json.loads(desc["ultrasonic_sensors"])) == len(cfg.ultrasonic.sensors)


def test_no_recorder_unless_asked(tmp_path: Path) -> None:
    from robotd.service.config import load_config

    assert open_recorder(None, load_config(REPO / "config.toml")) is None


# --------------------------------------------------------------------------- rotation and pruning
class _Clock:
    def __init__(self) -> None:
        self.t = 0.0
        self.wall = datetime(2026, 1, 1, tzinfo=UTC)

    def now(self) -> float:
        return self.t

    def utc(self) -> datetime:
        return self.wall

    def advance(self, s: float) -> None:
        self.t += s
        self.wall += timedelta(seconds=s)


def test_rotation_by_time_and_pruning_by_count(tmp_path: Path) -> None:
    clock = _Clock()
    cfg = RecordingConfig(enabled=True, dir=str(tmp_path / "rec"), max_file_duration=10.0, keep_files=3)
    rec = RotatingRecorder(cfg, "r1", clock=clock.now, wall=clock.utc)
    for k in range(50):  # 50 s, a message every second: a file every 10 s
        assert rec.record("state", samples.state("r1", cycle=k, stamp_ns=T0 + k * 10**9), T0 + k * 10**9)
        clock.advance(1.0)
    rec.close()
    files = sorted((tmp_path / "rec").glob("robotd-r1-*.mcap"))
    assert len(rec.files) == 5 and len(files) == 3
    assert files == rec.files[-3:]
    cycles = [[r.message["cycle"] for r in iter_recording(f)] for f in files]
    assert cycles == [list(range(20, 30)), list(range(30, 40)), list(range(40, 50))]


def test_rotation_by_size_and_pruning_by_total_size(tmp_path: Path) -> None:
    clock = _Clock()
    cfg = RecordingConfig(enabled=True, dir=str(tmp_path), max_file_size=1 * MIB, max_total_size=3 * MIB,
                          flush_interval=0.01, compression=Compression.NONE, keep_files=1000)
    rec = RotatingRecorder(cfg, "r1", clock=clock.now, wall=clock.utc)
    big = samples.health("r1").model_dump(mode="json")
    big["components"] = big["components"] * 200  # ~ 30 kB per message
    for k in range(400):
        clock.advance(0.02)
        rec.record("health", {**big, "stamp_ns": T0 + k}, T0 + k)
    rec.close()
    files = sorted(tmp_path.glob("*.mcap"))
    sizes = [f.stat().st_size for f in files]
    assert len(rec.files) > len(files) >= 2
    assert sum(sizes) <= 3 * MIB + 1 * MIB + 256 * 1024 + 50_000  # the limit plus the file being written
    # a file ends at the first message past the limit, counted in written chunks: at most one open
    # chunk (256 KiB) and one message (~41 kB) beyond it
    assert all(s < 1 * MIB + 256 * 1024 + 50_000 for s in sizes), sizes


def test_other_files_in_the_folder_are_never_pruned(tmp_path: Path) -> None:
    keep = tmp_path / "notes.mcap"
    keep.write_bytes(b"x")
    other_robot = tmp_path / "robotd-r2-20200101T000000.000000Z.mcap"
    other_robot.write_bytes(b"x")
    clock = _Clock()
    cfg = RecordingConfig(enabled=True, dir=str(tmp_path), max_file_duration=1.0, keep_files=1)
    rec = RotatingRecorder(cfg, "r1", clock=clock.now, wall=clock.utc)
    for k in range(5):
        rec.record("state", samples.state("r1", cycle=k), T0 + k)
        clock.advance(1.0)
    rec.close()
    assert keep.exists() and other_robot.exists()
    assert len(list(tmp_path.glob("robotd-r1-*.mcap"))) == 1


def test_recording_config_is_strict() -> None:
    with pytest.raises(ValidationError):
        RecordingConfig(max_file_size="64")  # type: ignore[arg-type]
    with pytest.raises(ValidationError):
        RecordingConfig(flush_interval=float("inf"))
    with pytest.raises(ValidationError):
        RecordingConfig(bogus=1)  # type: ignore[call-arg]


# --------------------------------------------------------------------------- crash safety
def test_a_file_cut_anywhere_reads_up_to_its_last_flush(tmp_path: Path) -> None:
    """A writer killed mid-chunk leaves no summary: every chunk before the cut is read back."""
    path = tmp_path / "run.mcap"
    rec = Recorder(path, "r1", flush_interval=1e-9)  # a chunk per message
    for k in range(40):
        rec.record("state", samples.state("r1", cycle=k, stamp_ns=T0 + k), T0 + k)
    rec._file.flush()  # the state a SIGKILL leaves: written chunks, no summary, no footer
    data = path.read_bytes()
    seen = []
    for cut in [*range(len(data) // 2, len(data), max(1, len(data) // 37)), len(data)]:
        (tmp_path / "cut.mcap").write_bytes(data[:cut])
        got = [r.message["cycle"] for r in iter_recording(tmp_path / "cut.mcap", topics=["state"])]
        assert got == list(range(len(got)))
        seen.append(len(got))
        fixed = recover_recording(tmp_path / "cut.mcap", tmp_path / "fixed.mcap")
        summary, messages = _read_all(tmp_path / "fixed.mcap")  # indexed: the plain reader opens it
        assert summary is not None
        assert [json.loads(m.data)["cycle"] for _s, c, m in messages if c.topic == "robot/r1/state"] == got
        assert fixed.messages == len(messages) and not fixed.complete  # no footer: cut short
    assert seen == sorted(seen) and seen[-1] == 40 and seen[0] < 40
    rec.close()
    whole = recover_recording(path, tmp_path / "whole.mcap")
    _summary, original = _read_all(path)
    assert whole.complete and whole.messages == len(original)
