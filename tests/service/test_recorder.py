"""MCAP recording: one channel per topic with its JSON schema, read back with mcap's own reader."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from mcap.reader import make_reader

from robotd.service import messages as m
from robotd.service.recorder import Recorder, iter_recording

from . import samples

T0 = 1_700_000_000_000_000_000


def test_every_topic_gets_a_channel_with_its_json_schema(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    msgs = samples.all_topics("r1")
    with Recorder(path, "r1") as rec:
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
