"""`robotctl foxglove` (a real process) between a real robotd and a real Foxglove WebSocket client.

The client speaks the Foxglove WebSocket protocol (subprotocol foxglove.sdk.v1) with the `websockets` library: it reads serverInfo and
advertise, subscribes to the channels, and decodes the binary MessageData frames (protobuf with
the schema the server advertised, JSON for robotd's channels).
"""

from __future__ import annotations

import asyncio
import base64
import json
import struct
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
import websockets

from .conftest import free_port, wait_until
from .daemon_support import RunningDaemon, sim_config
from .protobuf_decode import decoder

SUBPROTOCOL = "foxglove.sdk.v1"  # what foxglove-sdk servers speak (the ws-protocol framing)
WANTED = {
    "robot/testbot/foxglove/tf": "foxglove.FrameTransforms",
    "robot/testbot/foxglove/obstacles": "foxglove.SceneUpdate",
    "robot/testbot/foxglove/global_path": "foxglove.PosesInFrame",
    "robot/testbot/foxglove/footprint": "foxglove.SceneUpdate",
    "robot/testbot/state": "robotd.StateMsg",
}


async def _client(url: str, seconds: float) -> tuple[dict[str, Any], dict[str, list[tuple[float, Any]]]]:
    """Connect, subscribe to WANTED, collect decoded messages for `seconds`: (channels by topic, messages)."""
    got: dict[str, list[tuple[float, Any]]] = {}
    async with websockets.connect(url, subprotocols=[SUBPROTOCOL], open_timeout=10) as ws:
        t0 = time.monotonic()
        assert ws.subprotocol == SUBPROTOCOL
        channels: dict[str, Any] = {}
        info = None
        while not set(WANTED) <= set(channels):
            frame = json.loads(await asyncio.wait_for(ws.recv(), 10))
            if frame["op"] == "serverInfo":
                info = frame
            elif frame["op"] == "advertise":
                channels.update({c["topic"]: c for c in frame["channels"]})
        assert info is not None and info["name"] == "robotd testbot"
        subs = {i + 1: channels[topic] for i, topic in enumerate(WANTED)}
        await ws.send(json.dumps({"op": "subscribe",
                                  "subscriptions": [{"id": i, "channelId": c["id"]} for i, c in subs.items()]}))
        decoders = {
            i: decoder(c["schemaName"], base64.b64decode(c["schema"])) for i, c in subs.items() if c["encoding"] == "protobuf"
        }
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            try:
                frame = await asyncio.wait_for(ws.recv(), max(0.01, deadline - time.monotonic()))
            except TimeoutError:
                break
            if isinstance(frame, str):
                continue
            assert frame[0] == 0x01, frame[:1]  # MessageData
            sub_id, _stamp = struct.unpack_from("<IQ", frame, 1)
            payload = frame[13:]
            channel = subs[sub_id]
            body = decoders[sub_id].FromString(payload) if sub_id in decoders else json.loads(payload)
            got.setdefault(channel["topic"], []).append((time.monotonic() - t0, body))
    return channels, got


@pytest.mark.slow
def test_a_foxglove_client_receives_the_live_channels(tmp_path: Path) -> None:
    zport, wport = free_port(), free_port()
    cfg = sim_config("env1", zport)
    with RunningDaemon(cfg) as rd:
        assert rd.daemon is not None
        proc = subprocess.Popen(
            [sys.executable, "-m", "robotd.robotctl", "foxglove", "--connect", f"tcp/127.0.0.1:{zport}",
             "--robot-id", "testbot", "--port", str(wport), "--duration", "60"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )
        try:
            assert proc.stdout is not None
            line = proc.stdout.readline()
            assert f"ws://127.0.0.1:{wport}" in line, line + (proc.stderr.read() if proc.stderr else "")
            assert wait_until(lambda: rd.daemon is not None and rd.daemon.cycle > 5, timeout=30)
            channels, got = asyncio.run(_client(f"ws://127.0.0.1:{wport}", seconds=3.0))
        finally:
            proc.terminate()
            proc.wait(timeout=10)
    for topic, schema in WANTED.items():
        assert channels[topic]["schemaName"] == schema
        assert got.get(topic), f"nothing received on {topic}"
    first = {topic: msgs[0][0] for topic, msgs in got.items()}
    print("first message after connecting [s]: " + ", ".join(f"{t.rsplit('/', 1)[-1]} {s:.2f}" for t, s in first.items()))
    assert first["robot/testbot/foxglove/tf"] <= 2.0 and first["robot/testbot/state"] <= 2.0
    tf = got["robot/testbot/foxglove/tf"][-1][1].transforms[0]
    assert (tf.parent_frame_id, tf.child_frame_id) == ("odom", "base_link")
    state = got["robot/testbot/state"][-1][1]
    assert state["robot_id"] == "testbot" and "pose" in state
    assert len(got["robot/testbot/foxglove/tf"]) >= 10  # ~10 Hz over 3 s
    assert got["robot/testbot/foxglove/global_path"][-1][1].frame_id == "odom"


@pytest.mark.slow
def test_the_daemon_serves_foxglove_itself_when_configured() -> None:
    zport, wport = free_port(), free_port()
    cfg = sim_config("env1", zport, foxglove={"enabled": True, "port": wport})
    with RunningDaemon(cfg) as rd:
        assert wait_until(lambda: rd.daemon is not None and rd.daemon.cycle > 5, timeout=30)
        channels, got = asyncio.run(_client(f"ws://127.0.0.1:{wport}", seconds=1.5))
    assert got.get("robot/testbot/foxglove/tf") and got.get("robot/testbot/state")
    assert channels["robot/testbot/foxglove/obstacles"]["schemaName"] == "foxglove.SceneUpdate"
