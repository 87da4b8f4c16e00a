"""The daemon's own recording (the real daemon on the twin): JSON and Foxglove channels, camera, metadata."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from mcap.reader import make_reader

from .conftest import free_port, wait_until
from .daemon_support import RunningDaemon, sim_config
from .protobuf_decode import decode


@pytest.mark.slow
def test_a_daemon_recording_has_the_foxglove_channels_and_metadata(tmp_path: Path) -> None:
    cfg = sim_config("env1", free_port(), camera={"enabled": True},
                     recording={"enabled": True, "dir": str(tmp_path / "rec"), "camera_interval": 0.5})
    with RunningDaemon(cfg) as rd:
        assert rd.daemon is not None
        assert wait_until(lambda: rd.daemon is not None and rd.daemon.cycle >= 40, timeout=60)
    (path,) = (tmp_path / "rec").glob("robotd-testbot-*.mcap")
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        counts = {summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()}
        images = [(s, m) for s, c, m in reader.iter_messages(topics=["robot/testbot/foxglove/camera"])]
    st = summary.statistics
    duration = (st.message_end_time - st.message_start_time) / 1e9
    print(f"recorded {duration:.1f} s: tf {counts['robot/testbot/foxglove/tf'] / duration:.2f} Hz, "
          f"camera {counts.get('robot/testbot/foxglove/camera', 0)} images")
    for name in ("tf", "footprint", "obstacles", "local_trajectory", "global_path", "log", "camera"):
        assert counts.get(f"robot/testbot/foxglove/{name}", 0) > 0, name
    assert counts["robot/testbot/foxglove/tf"] == counts["robot/testbot/state"]  # one transform per state
    assert meta["robotd"]["robot_id"] == "testbot"
    assert json.loads(meta["config"]["json"])["recording"]["enabled"] is True
    schema, msg = images[-1]
    image = decode(schema.name, schema.data, msg.data)
    assert image["format"] == "jpeg" and image["frameId"] == "camera"
