"""[ros2]: robotd telemetry as CDR standard messages, decoded with rosbags from a real zenoh subscriber."""

from __future__ import annotations

import math
import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from robotd.telemetry.ros2_msgs import Distro, RangeSpec, Ros2Encoder, typestore

from . import samples
from .conftest import free_port, wait_until
from .daemon_support import RunningDaemon, sim_config


@pytest.mark.parametrize("distro", list(Distro))
def test_every_topic_round_trips_through_cdr(distro: Distro) -> None:
    enc = Ros2Encoder("robot1", distro, {"front": RangeSpec(math.radians(30), 0.2, 4.0)})
    store = typestore(distro)
    msgs = {t: m.model_dump(mode="json") for t, m in samples.all_topics("r1").items()}
    out = {r.key: store.deserialize_cdr(r.cdr, r.msgtype) for t, m in msgs.items() for r in enc.encode(t, m)}
    types = {r.key: r.msgtype for t, m in msgs.items() for r in enc.encode(t, m)}
    assert types["robot1/odom"] == "nav_msgs/msg/Odometry"
    assert types["robot1/plan"] == "nav_msgs/msg/Path"
    assert types["robot1/obstacles"] == "visualization_msgs/msg/MarkerArray"
    assert types["robot1/diagnostics"] == "diagnostic_msgs/msg/DiagnosticArray"
    state = msgs["state"]
    odom = out["robot1/odom"]
    assert (odom.header.frame_id, odom.child_frame_id) == ("odom", "base_link")
    assert odom.pose.pose.position.x == pytest.approx(state["pose"]["x"])
    assert 2 * math.atan2(odom.pose.pose.orientation.z, odom.pose.pose.orientation.w) == pytest.approx(state["pose"]["yaw"])
    assert odom.twist.twist.linear.x == pytest.approx(state["velocity"]["v"])
    assert odom.header.stamp.sec * 10**9 + odom.header.stamp.nanosec == state["stamp_ns"]
    path = out["robot1/plan"]
    assert [(p.pose.position.x, p.pose.position.y) for p in path.poses] == [tuple(w) for w in msgs["plan"]["global_path"]]
    markers = out["robot1/obstacles"].markers
    assert markers[0].action == 3 and len(markers) == 1 + len(msgs["obstacles"]["obstacles"])  # DELETEALL first
    ranges = {k: v for k, v in out.items() if k.startswith("robot1/range/")}
    assert len(ranges) == len(msgs["sensors/ultrasonic"]["readings"])
    for reading in msgs["sensors/ultrasonic"]["readings"]:
        r = ranges[f"robot1/range/{reading['name']}"]
        assert r.radiation_type == 0 and r.header.frame_id == reading["name"]
        assert r.range == (math.inf if reading["range_m"] is None else pytest.approx(reading["range_m"]))
    front = ranges.get("robot1/range/front")
    if front is not None:
        assert front.field_of_view == pytest.approx(math.radians(30))
    diag = out["robot1/diagnostics"].status
    assert [s.name for s in diag[:-1]] == [f"robotd/r1/{c['name']}" for c in msgs["health"]["components"]]
    levels = {"ok": 0, "stale": 3, "fault": 2, "down": 2}
    assert [s.level for s in diag[:-1]] == [levels[c["state"]] for c in msgs["health"]["components"]]


def test_the_namespace_gives_the_bridge_keys() -> None:
    assert Ros2Encoder("a/b").key("odom") == "a/b/odom"
    assert Ros2Encoder("/a/").key("odom") == "a/odom"
    assert Ros2Encoder("").key("odom") == "odom"


def test_the_two_distros_differ_where_ros_does() -> None:
    """Jazzy's Range has `variance`, Humble's has not: encoding for the wrong one is another byte layout."""
    reading = samples.ultrasonic("r1").model_dump(mode="json")
    humble = Ros2Encoder("r", Distro.HUMBLE).encode("sensors/ultrasonic", reading)[0].cdr
    jazzy = Ros2Encoder("r", Distro.JAZZY).encode("sensors/ultrasonic", reading)[0].cdr
    assert len(jazzy) == len(humble) + 4


@pytest.mark.slow
def test_the_daemon_publishes_cdr_a_zenoh_subscriber_decodes(tmp_path: Path) -> None:
    from robotd.service.zenoh_config import client_config
    from robotd.service.zenoh_link import open_client

    port = free_port()
    cfg = sim_config("env1", port, ros2={"enabled": True, "namespace": "bot", "distro": "humble"})
    store = typestore(Distro.HUMBLE)
    got: dict[str, list[bytes]] = {}
    lock = threading.Lock()

    def on_sample(sample: Any) -> None:
        with lock:
            got.setdefault(str(sample.key_expr), []).append(sample.payload.to_bytes())

    with RunningDaemon(cfg):
        endpoints = [f"tcp/127.0.0.1:{port}"]
        session = open_client(client_config(endpoints), endpoints)
        sub = session.declare_subscriber("bot/**", on_sample)
        try:
            assert wait_until(lambda: {"bot/odom", "bot/plan", "bot/diagnostics", "bot/obstacles"} <= set(got),
                              timeout=30), sorted(got)
            assert wait_until(lambda: len(got.get("bot/odom", [])) >= 5, timeout=10)

            def planned() -> bool:
                with lock:
                    last = got["bot/plan"][-1]
                return len(store.deserialize_cdr(last, "nav_msgs/msg/Path").poses) >= 2

            assert wait_until(planned, timeout=30), "no global path published"
        finally:
            sub.undeclare()
            session.close()
    odom = store.deserialize_cdr(got["bot/odom"][-1], "nav_msgs/msg/Odometry")
    assert odom.child_frame_id == "base_link" and np.isfinite(odom.pose.pose.position.x)
    path = store.deserialize_cdr(got["bot/plan"][-1], "nav_msgs/msg/Path")
    assert len(path.poses) >= 2
    diag = store.deserialize_cdr(got["bot/diagnostics"][-1], "diagnostic_msgs/msg/DiagnosticArray")
    assert any(s.name.endswith("/motors") for s in diag.status)
    ranges = [k for k in got if k.startswith("bot/range/")]
    assert len(ranges) == len(cfg.ultrasonic.sensors)
    r = store.deserialize_cdr(got[ranges[0]][-1], "sensor_msgs/msg/Range")
    assert r.max_range == pytest.approx(cfg.ultrasonic.sensors[0].max_range)
    store.deserialize_cdr(got["bot/obstacles"][-1], "visualization_msgs/msg/MarkerArray")
