"""The ultrasonic twin: ray-cast ranges over the beam cone, noise, frames, faults, ptys."""

from __future__ import annotations

import math
import os
import select

import numpy as np
import pytest
from pydantic import ValidationError

from firmware_sim.ultrasonic_twin import UltrasonicTwin
from hal.ultrasonic import FrameParser, UltrasonicConfig, UltrasonicSensorConfig, paper_layout
from robotd.description import MountPose


class Scene:
    """Circles inside an optional box of walls [0, W] x [0, H]; a robot pose."""

    def __init__(self, pose: tuple[float, float, float], circles: list[tuple[float, float, float]] = (),
                 box: tuple[float, float] | None = None) -> None:
        self.robot_pose = np.array(pose, dtype=float)
        self.circles = np.array(circles, dtype=float).reshape(-1, 3)
        self.box = box

    def raycast(self, origins: np.ndarray, angles: np.ndarray, max_range: float) -> np.ndarray:
        d = np.stack([np.cos(angles), np.sin(angles)], axis=1)
        best = np.full(len(angles), np.inf)
        for cx, cy, r in self.circles:
            rel = origins - (cx, cy)
            b = np.einsum("ij,ij->i", d, rel)
            c = np.einsum("ij,ij->i", rel, rel) - r * r
            disc = b * b - c
            t = -b - np.sqrt(np.where(disc >= 0, disc, np.nan))
            best = np.where(np.isfinite(t) & (t >= 0) & (t < best), t, best)
        if self.box is not None:
            with np.errstate(divide="ignore", invalid="ignore"):
                for axis, size in enumerate(self.box):
                    limit = np.where(d[:, axis] > 0, size, 0.0)
                    t = (limit - origins[:, axis]) / d[:, axis]
                    best = np.where((t >= 0) & (t < best), t, best)
        return np.where(best <= max_range, best, np.inf)


def one_sensor(yaw: float = 0.0, half: float = math.radians(15)) -> list[UltrasonicSensorConfig]:
    return [UltrasonicSensorConfig(name="s", mount=MountPose(x=0.0, y=0.0, yaw=yaw), cone_half_angle=half)]


def test_wall_ahead_of_the_paper_layout() -> None:
    # robot at (5, 5) facing +x inside a 7 m x 20 m box: the front sensors (x = 0.375 on the body)
    # see the wall x = 7 at 1.625 m; the side sensors see y = 0 and y = 20 walls (beyond 4.5 m: none)
    twin = UltrasonicTwin(Scene((5.0, 5.0, 0.0), box=(7.0, 20.0)), paper_layout(), open_ptys=False)
    r = twin.true_ranges()
    assert r[0] == pytest.approx(1.625)
    assert r[1] == pytest.approx(1.625)
    assert r[2] == math.inf  # left: y = 20 is 14.8 m away
    assert r[3] == math.inf  # right: y = 0 is 4.8 m away, beyond the 4.5 m the sensor reaches


def test_mount_poses_turn_with_the_robot() -> None:
    # the same scene rotated by 90 degrees: robot facing +y, wall y = 7
    twin = UltrasonicTwin(Scene((5.0, 5.0, math.pi / 2), box=(20.0, 7.0)), paper_layout(), open_ptys=False)
    poses = twin.sensor_poses()
    assert poses[0] == pytest.approx([5.0 - 0.1, 5.375, math.pi / 2 + math.radians(15)])
    assert twin.true_ranges()[0] == pytest.approx(1.625)


@pytest.mark.parametrize(("bearing_deg", "seen"), [(0.0, True), (10.0, True), (-10.0, True), (25.0, False)])
def test_beam_cone_sees_off_axis_targets(bearing_deg: float, seen: bool) -> None:
    b = math.radians(bearing_deg)
    scene = Scene((0.0, 0.0, 0.0), circles=[(2.0 * math.cos(b), 2.0 * math.sin(b), 0.05)])
    twin = UltrasonicTwin(scene, one_sensor(), rays_per_beam=7, open_ptys=False)
    r = twin.true_ranges()[0]
    if seen:
        assert r == pytest.approx(1.95, abs=1e-9)
    else:
        assert r == math.inf


def test_noise_is_within_one_centimetre() -> None:
    twin = UltrasonicTwin(Scene((0.0, 0.0, 0.0), circles=[(2.5, 0.0, 0.5)]), one_sensor(), seed=3, open_ptys=False)
    mm = np.array([twin.measure_mm()[0] for _ in range(400)])
    assert np.all(np.abs(mm - 2000) <= 10)
    assert mm.std() > 3.0  # the noise is there (uniform +-10 mm has a std of 5.8 mm)


def test_nothing_in_reach_sends_the_no_echo_value() -> None:
    twin = UltrasonicTwin(Scene((0.0, 0.0, 0.0)), paper_layout(), open_ptys=False)
    assert twin.measure_mm() == [4500] * 4
    parser = FrameParser()
    assert parser.feed(twin.frames()["left"]) == [4500]


def test_frames_decode_to_the_measurement() -> None:
    twin = UltrasonicTwin(Scene((0.0, 0.0, 0.0), circles=[(1.5, 0.0, 0.5)]), one_sensor(), noise=0.0, open_ptys=False)
    assert FrameParser().feed(twin.frames()["s"]) == [1000]


# ---------------------------------------------------------------- faults


def make_twin(**kw: object) -> UltrasonicTwin:
    return UltrasonicTwin(Scene((0.0, 0.0, 0.0), circles=[(1.5, 0.0, 0.5)]), one_sensor(), noise=0.0,
                          open_ptys=False, **kw)


def test_stopped_sensor_sends_nothing() -> None:
    twin = make_twin()
    twin.faults["s"].stopped = True
    assert twin.frames() == {"s": b""}
    twin.faults["s"].stopped = False
    assert FrameParser().feed(twin.frames()["s"]) == [1000]


def test_stuck_sensor_repeats_its_value() -> None:
    twin = make_twin()
    twin.faults["s"].stuck_mm = 777
    parser = FrameParser()
    assert [parser.feed(twin.frames()["s"]) for _ in range(3)] == [[777]] * 3


def test_bad_checksums_are_rejected_by_the_parser() -> None:
    twin = make_twin(seed=1)
    twin.faults["s"].bad_checksum_rate = 1.0
    parser = FrameParser()
    out = [mm for _ in range(20) for mm in parser.feed(twin.frames()["s"])]
    assert out == []
    assert parser.counters["bad_checksum"] == 20 == twin.counters["bad_checksum"]


def test_split_frames_reassemble_across_writes() -> None:
    twin = make_twin(seed=2)
    twin.faults["s"].split_rate = 1.0
    parser = FrameParser()
    chunks = [twin.frames()["s"] for _ in range(10)]
    # every write holds a partial frame: the first a head, the others a tail and the next head
    assert len(chunks[0]) < 4
    assert all(c[0] != 0xFF for c in chunks[1:])
    out = [mm for c in chunks for mm in parser.feed(c)]
    assert out == [1000] * 9  # the tenth frame's tail is still in the twin
    assert parser.counters["bad_checksum"] == 0


def test_stream_starting_mid_frame_is_one_shot() -> None:
    twin = make_twin(seed=4)
    twin.faults["s"].start_mid_frame = True
    first = twin.frames()["s"]
    assert 0 < len(first) < 4 and first[0] != 0xFF
    assert twin.faults["s"].start_mid_frame is False
    parser = FrameParser()
    assert parser.feed(first) == []
    assert parser.feed(twin.frames()["s"]) == [1000]
    assert parser.counters["skipped_bytes"] == len(first)


def test_garbage_bursts_do_not_hide_the_true_range() -> None:
    twin = make_twin(seed=5)
    twin.faults["s"].garbage_rate = 1.0
    twin.faults["s"].garbage_length = 9
    parser = FrameParser()
    out = [mm for _ in range(200) for mm in parser.feed(twin.frames()["s"])]
    assert twin.counters["garbage_bursts"] == 200
    # random garbage can mimic a frame now and then (1 in 256 per 0xFF byte); the real ones get through
    assert out.count(1000) >= 195
    assert len(out) - out.count(1000) <= 10
    assert parser.counters["skipped_bytes"] > 0


def test_fault_settings_are_validated_at_run_time() -> None:
    twin = make_twin()
    with pytest.raises(ValidationError):
        twin.faults["s"].bad_checksum_rate = 2.0
    with pytest.raises(ValidationError):
        twin.faults["s"].stuck_mm = -5


# ---------------------------------------------------------------- ptys


def read_available(fd: int) -> bytes:
    data = b""
    while select.select([fd], [], [], 0.5)[0]:
        chunk = os.read(fd, 4096)
        if not chunk:
            break
        data += chunk
        if len(data) >= 8:
            break
    return data


def test_each_sensor_streams_on_its_own_pty(tmp_path: object) -> None:
    twin = UltrasonicTwin(Scene((5.0, 5.0, 0.0), box=(7.0, 20.0)), paper_layout(), noise=0.0,
                          link_dir=str(tmp_path))
    try:
        ports = twin.ports
        assert sorted(ports) == ["front_left", "front_right", "left", "right"]
        assert len(set(os.path.realpath(p) for p in ports.values())) == 4
        fd = os.open(ports["front_left"], os.O_RDONLY | os.O_NOCTTY)
        try:
            sent = twin.emit()
            sent2 = twin.emit()
            got = read_available(fd)
            assert got == sent["front_left"] + sent2["front_left"]
            assert FrameParser().feed(got) == [1625, 1625]
        finally:
            os.close(fd)
        cfg = UltrasonicConfig(sensors=paper_layout()).with_ports(twin.ports)
        assert [s.port for s in cfg.sensors] == [ports[n] for n in twin.names]
    finally:
        twin.close()
    assert not any(os.path.lexists(tmp_path / n) for n in ("front_left", "left"))  # links removed


def test_unplug_and_replug_keep_the_link_path(tmp_path: object) -> None:
    twin = UltrasonicTwin(Scene((0.0, 0.0, 0.0)), one_sensor(), link_dir=str(tmp_path))
    try:
        path = twin.ports["s"]
        twin.unplug("s")
        assert "s" not in twin.ports and not os.path.lexists(path)
        twin.emit()  # writing to an unplugged sensor is harmless
        assert twin.counters["write_errors"] == 0
        assert twin.replug("s") == path
        fd = os.open(path, os.O_RDONLY | os.O_NOCTTY)
        try:
            sent = twin.emit()["s"]
            assert read_available(fd) == sent
        finally:
            os.close(fd)
    finally:
        twin.close()
