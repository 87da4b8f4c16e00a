"""SimRig end to end on real parts: the ODrive twin on a python-can virtual bus driven by the
hal.motors driver, ptys read and parsed with hal.ultrasonic's parser, the MJPEG stream over real
HTTP on 127.0.0.1 opened with cv2.VideoCapture, faults switched on and off at run time."""

from __future__ import annotations

import asyncio
import json
import math
import os
import select
import threading
import time
import urllib.error
import urllib.request
import uuid
from collections.abc import Callable, Iterator

import cv2
import numpy as np
import pytest

from firmware_sim.rig import FaultError, SimRig, SimRigConfig, parse_fault
from firmware_sim.world import PhysicsParams, ScenarioError, load_scenario, parse_scenario
from hal.camera.config import CameraConfig
from hal.camera.driver import CameraDriver
from hal.motors import MotorDriver, create_motor_driver
from hal.motors.config import MotorsConfig
from hal.ultrasonic import UltrasonicConfig, UltrasonicDriver
from hal.ultrasonic.frame import FrameParser
from robotd.description import WheelTransmission

QUIET = PhysicsParams(disturbance_std=0.0)
SIDE_WALL_RANGE = (2.0 - 0.2 * math.sin(math.pi / 4)) / math.cos(math.radians(30.0))  # [m], env1's start


def rig_config(**overrides: object) -> SimRigConfig:
    values: dict[str, object] = {
        "motors": MotorsConfig(interface="virtual", channel=f"rig-{uuid.uuid4()}"),
        "physics": QUIET,
    }
    values.update(overrides)
    return SimRigConfig.model_validate(values)


def driver_motors(rig: SimRig) -> MotorsConfig:
    """The daemon's [motors] as the rig was configured with, pointed at the rig's bus."""
    ends = rig.endpoints()
    values = {**rig.config.motors.model_dump(), "interface": ends.can_interface, "channel": ends.can_channel}
    return MotorsConfig.model_validate(values)


@pytest.fixture
def rig() -> Iterator[SimRig]:
    with SimRig(load_scenario("env1"), rig_config()) as running:
        yield running


def wait_until(cond: Callable[[], bool], timeout: float = 5.0, what: str = "condition") -> None:
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            raise AssertionError(f"{what} not reached within {timeout} s")
        time.sleep(0.02)


def read_ptys(paths: list[str], seconds: float) -> list[bytes]:
    """Everything each sensor sends in `seconds` (plus what was already waiting), read together."""
    fds = [os.open(p, os.O_RDONLY | os.O_NOCTTY | os.O_NONBLOCK) for p in paths]
    data = {fd: bytearray() for fd in fds}
    try:
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            ready, _, _ = select.select(fds, [], [], left)
            for fd in ready:
                data[fd] += os.read(fd, 4096)
    finally:
        for fd in fds:
            os.close(fd)
    return [bytes(data[fd]) for fd in fds]


def read_pty(path: str, seconds: float) -> bytes:
    return read_ptys([path], seconds)[0]


def parsed(path: str, seconds: float) -> tuple[list[int], FrameParser]:
    parser = FrameParser()
    return parser.feed(read_pty(path, seconds)), parser


def open_fds() -> set[str]:
    return set(os.listdir("/proc/self/fd"))


# --------------------------------------------------------------------------- lifecycle


def test_start_stop_repeatedly_leaves_no_threads_fds_or_ports() -> None:
    threads_before = set(threading.enumerate())
    fds_before = open_fds()
    rig = SimRig(load_scenario("env1"), rig_config())
    assert not rig.running
    for _ in range(3):
        rig.start()
        rig.start()  # idempotent
        assert rig.running
        ports = rig.ultrasonic_ports
        url = rig.camera_url
        assert sorted(ports) == ["front_left", "front_right", "left", "right"]
        assert all(os.path.exists(p) for p in ports.values())
        assert url.startswith("http://127.0.0.1:") and url.endswith("/stream")
        rig.stop()
        rig.stop()  # idempotent
        assert not rig.running
        assert not any(os.path.exists(p) for p in ports.values())  # the ptys are gone
        with pytest.raises(urllib.error.URLError):
            urllib.request.urlopen(url.replace("/stream", "/snapshot.jpg"), timeout=2)
        with pytest.raises(RuntimeError, match="not started"):
            _ = rig.ultrasonic_ports
    wait_until(lambda: set(threading.enumerate()) <= threads_before, what="every rig thread ended")
    assert open_fds() == fds_before


def test_context_manager_and_restart_keep_the_world_clock() -> None:
    rig = SimRig(load_scenario("env1"), rig_config(camera_enabled=False))
    with rig:
        wait_until(lambda: rig.truth().time > 0.2, what="world time advancing")
    t_stopped = rig.truth().time
    assert not rig.running
    time.sleep(0.1)
    assert rig.truth().time == t_stopped  # the clock stops with the rig
    with rig:
        wait_until(lambda: rig.truth().time > t_stopped + 0.2, what="world time advancing after a restart")
        with pytest.raises(RuntimeError, match="disabled"):
            _ = rig.camera_url
        assert rig.ports()["camera_url"] is None


def test_a_bus_that_cannot_open_leaves_nothing_behind() -> None:
    fds_before = open_fds()

    def broken_bus(interface: str, channel: str) -> object:
        raise OSError(97, "Address family not supported by protocol")

    rig = SimRig(load_scenario("env1"), rig_config(), bus_factory=broken_bus)  # type: ignore[arg-type]
    with pytest.raises(OSError, match="Address family"):
        rig.start()
    assert not rig.running
    assert open_fds() == fds_before


def test_bad_start_and_bad_fault_targets_are_refused() -> None:
    blocked = load_scenario("env1").model_dump()
    blocked["obstacles"] = [{"shape": "circle", "center": [2.0, 2.0], "radius": 0.5}]
    with pytest.raises(ScenarioError, match="touches"):
        SimRig(parse_scenario(blocked), rig_config())
    with pytest.raises(FaultError, match="no ultrasonic sensor 'rear'"):
        SimRig(load_scenario("env1"), rig_config(), faults=[parse_fault("serial_stop:rear")])
    with pytest.raises(FaultError, match="camera is disabled"):
        SimRig(load_scenario("env1"), rig_config(camera_enabled=False), faults=[parse_fault("camera=lost")])
    rig = SimRig(load_scenario("env1"), rig_config())
    with pytest.raises(RuntimeError, match="not started"):
        rig.set_can_silent("left")


# --------------------------------------------------------------------------- sensors


def test_ptys_stream_a02yyuw_frames_of_the_true_ranges(rig: SimRig) -> None:
    ports = rig.ultrasonic_ports
    readings: dict[str, tuple[list[int], FrameParser]] = {}
    for name, data in zip(ports, read_ptys(list(ports.values()), 0.6), strict=True):
        parser = FrameParser()
        readings[name] = (parser.feed(data), parser)
    with rig.lock:
        expected = dict(zip(rig.ultrasonic.names, rig.ultrasonic.true_ranges(), strict=True))
    no_echo = rig.ultrasonic.no_echo_mm
    for name, (distances, parser) in readings.items():
        assert len(distances) >= 4, name  # ~10 frames/s
        assert parser.counters["bad_checksum"] == 0 and parser.counters["skipped_bytes"] == 0
        true_mm = expected[name] * 1000.0
        for mm in distances:  # the robot stands still: noise +-10 mm, rounded to 1 mm
            assert (mm == no_echo) if math.isinf(true_mm) else abs(mm - true_mm) <= 11.0, (name, mm, true_mm)
    # env1's start (2, 2) facing 45 degrees: each side sensor sits 0.2 m off the centre line and
    # its cone's outer edge (15 degrees off the beam axis) meets the border wall first
    assert expected["left"] == pytest.approx(SIDE_WALL_RANGE, abs=0.005)
    assert expected["right"] == pytest.approx(SIDE_WALL_RANGE, abs=0.005)


def test_camera_stream_opens_with_videocapture(rig: SimRig) -> None:
    params = [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, 5000, cv2.CAP_PROP_READ_TIMEOUT_MSEC, 5000]
    cap = cv2.VideoCapture(rig.camera_url, cv2.CAP_FFMPEG, params)
    try:
        assert cap.isOpened()
        ok, image = cap.read()
        assert ok and image.shape == (240, 320, 3)
        assert image.std() > 5.0  # a rendered scene, not a blank picture
    finally:
        cap.release()


def test_endpoints_point_the_daemons_drivers_at_the_rig(rig: SimRig) -> None:
    ends = rig.endpoints()
    assert (ends.can_interface, ends.can_channel) == rig.can_bus
    assert ends.ultrasonic_ports == rig.ultrasonic_ports and sorted(ends.ultrasonic_ports) == sorted(rig.config.ultrasonic.names)
    assert ends.camera_url is not None and ends.camera_url == rig.camera_url
    ultrasonic = UltrasonicConfig().with_ports(ends.ultrasonic_ports)
    camera_config = CameraConfig(source=ends.camera_url, backend="ffmpeg")

    async def sonars() -> dict[str, float]:
        driver = UltrasonicDriver(ultrasonic)
        driver.start()
        try:
            for _ in range(250):
                if all(r is not None for r in driver.readings().values()):
                    break
                await asyncio.sleep(0.02)
            return driver.ranges()
        finally:
            await driver.shutdown()

    ranges = asyncio.run(sonars())
    assert ranges["left"] == pytest.approx(SIDE_WALL_RANGE, abs=0.02)
    camera = CameraDriver(camera_config)
    camera.start()
    try:
        wait_until(lambda: camera.latest() is not None, timeout=10.0, what="a camera frame through hal.camera")
        frame = camera.latest()
        assert frame is not None and frame.image.shape == (240, 320, 3)
    finally:
        assert camera.stop()


# --------------------------------------------------------------------------- motors


async def _drive(driver: MotorDriver, left: float, right: float, seconds: float) -> None:
    for _ in range(int(seconds / 0.05)):
        driver.command(left, right)
        await asyncio.sleep(0.05)


def test_motor_driver_drives_the_rigs_robot() -> None:
    transmission = WheelTransmission(gear_ratio=3.0, direction_left=-1, direction_right=1)
    motors = MotorsConfig(interface="virtual", channel=f"rig-{uuid.uuid4()}", node_id_left=5, node_id_right=9,
                          transmission=transmission)
    rig = SimRig(load_scenario("env1"), rig_config(motors=motors, camera_enabled=False))
    with rig:
        start = rig.truth()

        async def body() -> None:
            driver = create_motor_driver(driver_motors(rig))
            await driver.configure()
            await driver.activate()
            try:
                await _drive(driver, 0.3, 0.3, 1.5)
                state = driver.state()
                assert state.left.velocity == pytest.approx(0.3, abs=0.03)
                assert state.right.velocity == pytest.approx(0.3, abs=0.03)
                np.testing.assert_allclose(rig.truth().wheel_speeds, [0.3, 0.3], atol=0.03)
            finally:
                await driver.shutdown()

        asyncio.run(asyncio.wait_for(body(), timeout=30.0))
        moved = rig.truth()
    dx, dy = moved.pose[0] - start.pose[0], moved.pose[1] - start.pose[1]
    heading = start.pose[2]
    along = dx * math.cos(heading) + dy * math.sin(heading)
    across = -dx * math.sin(heading) + dy * math.cos(heading)
    assert along > 0.3  # ~0.45 m at 0.3 m/s for 1.5 s: forward along the start heading
    assert abs(across) < 0.02 and abs(moved.pose[2] - heading) < 0.05
    assert moved.distance_travelled == pytest.approx(along, abs=0.02)
    assert not moved.collided and moved.goal_distance < start.goal_distance


def test_can_faults_switch_on_and_off() -> None:
    rig = SimRig(load_scenario("env1"), rig_config(camera_enabled=False))

    def axis(node: int) -> dict[str, object]:
        return rig.odrive.snapshot()["axes"][node]  # type: ignore[no-any-return]

    async def body() -> None:
        driver = create_motor_driver(driver_motors(rig))
        await driver.configure()
        await driver.activate()
        loop = asyncio.get_running_loop()

        async def until(cond: Callable[[], bool], what: str, timeout: float = 5.0) -> None:
            end = loop.time() + timeout
            while not cond():
                if loop.time() > end:
                    raise AssertionError(f"{what} not reached within {timeout} s")
                driver.command(0.1, 0.1) if driver.lifecycle == "active" else None
                await asyncio.sleep(0.05)

        try:
            # a silent node: hears nothing (its watchdog expires), sends nothing (no heartbeats)
            rig.set_can_silent("left")
            await until(lambda: axis(0)["state"] == "IDLE", "left axis disarmed by its watchdog")
            assert int(axis(0)["axis_error"]) & rig.config.motors.watchdog_error_bit  # type: ignore[call-overload]
            await until(lambda: driver.state().left.heartbeat_age > 0.5, "left heartbeats gone")
            assert axis(1)["state"] == "CLOSED_LOOP_CONTROL"
            rig.set_can_silent("left", False)
            await until(lambda: driver.state().left.heartbeat_age < 0.3, "left heartbeats back")
            await driver.clear_and_activate()
            assert axis(0)["state"] == "CLOSED_LOOP_CONTROL" and axis(0)["axis_error"] == 0
            # a motor error disarms the axis; the driver names it; Clear_Errors clears it
            rig.inject_motor_error("right")
            await until(lambda: "MOTOR_FAILED" in driver.state().right.axis_errors, "MOTOR_FAILED reported")
            assert axis(1)["state"] == "IDLE"
            await driver.clear_and_activate()
            assert axis(1)["axis_error"] == 0
            # every frame to the twin lost: both watchdogs expire; switched off, re-arming works
            rig.apply_fault(parse_fault("can_loss:rx=1"))
            await until(lambda: axis(0)["state"] == axis(1)["state"] == "IDLE", "both axes disarmed")
            rig.apply_fault(parse_fault("can_loss:rx=1"), on=False)
            await driver.clear_and_activate()
            assert axis(0)["state"] == axis(1)["state"] == "CLOSED_LOOP_CONTROL"
            rig.apply_fault(parse_fault("can_delay:tx=0.05"))
            assert rig.odrive.tx_link.delay == 0.05 and rig.odrive.rx_link.delay == 0.0
            rig.apply_fault(parse_fault("can_delay:tx=0.05"), on=False)
            assert rig.odrive.tx_link.delay == 0.0
        finally:
            await driver.shutdown()

    with rig:
        asyncio.run(asyncio.wait_for(body(), timeout=60.0))
    switched = [(text, on) for _, text, on in rig.fault_log]
    assert switched == [("can_loss:rx=1", True), ("can_loss:rx=1", False),
                        ("can_delay:tx=0.05", True), ("can_delay:tx=0.05", False)]


def test_serial_faults_switch_on_and_off(rig: SimRig) -> None:
    path = rig.ultrasonic_ports["front_left"]
    other = rig.ultrasonic_ports["left"]

    rig.set_serial_fault("front_left", stuck_mm=1234)
    read_pty(path, 0.15)
    distances, _ = parsed(path, 0.5)
    assert distances and set(distances) == {1234}
    assert 1234 not in parsed(other, 0.3)[0]
    rig.set_serial_fault("front_left", stuck_mm=None)

    rig.apply_fault(parse_fault("serial_stop:front_left"))
    read_pty(path, 0.15)
    assert read_pty(path, 0.5) == b""
    assert parsed(other, 0.3)[0]  # the other sensors go on
    rig.apply_fault(parse_fault("serial_stop:front_left"), on=False)
    assert parsed(path, 0.5)[0]

    rig.apply_fault(parse_fault("serial_bad_checksum:all=1"))
    read_pty(path, 0.15)
    distances, parser = parsed(path, 0.5)
    assert distances == [] and parser.counters["bad_checksum"] >= 3
    rig.apply_fault(parse_fault("serial_bad_checksum:all=1"), on=False)

    rig.apply_fault(parse_fault("serial_garbage:front_left=1"))
    read_pty(path, 0.15)
    distances, parser = parsed(path, 0.5)
    assert parser.counters["skipped_bytes"] > 0 and distances  # garbage before every frame: resynchronised
    rig.apply_fault(parse_fault("serial_garbage:front_left=1"), on=False)
    read_pty(path, 0.15)
    distances, parser = parsed(path, 0.5)
    assert distances and parser.counters["skipped_bytes"] == 0 and parser.counters["bad_checksum"] == 0
    with pytest.raises(ValueError, match="no ultrasonic sensor 'rear'"):
        rig.set_serial_fault("rear", stopped=True)
    with pytest.raises(ValueError):
        rig.set_serial_fault("left", garbage_rate=2.0)  # UltrasonicFaults validates on assignment


def _snapshot(url: str) -> tuple[int, bytes]:
    try:
        with urllib.request.urlopen(url.replace("/stream", "/snapshot.jpg"), timeout=5) as reply:
            return reply.status, reply.read()
    except urllib.error.HTTPError as err:
        return err.code, b""


def test_camera_faults_switch_on_and_off(rig: SimRig) -> None:
    url = rig.camera_url
    status, first = _snapshot(url)
    assert status == 200 and first[:2] == b"\xff\xd8"  # a JPEG
    rig.apply_fault(parse_fault("camera=lost"))
    assert _snapshot(url)[0] == 503
    rig.apply_fault(parse_fault("camera=lost"), on=False)
    assert _snapshot(url)[0] == 200
    rig.set_camera_fault("frozen")
    frozen = _snapshot(url)[1]
    time.sleep(0.35)  # several frames rendered meanwhile
    assert _snapshot(url)[1] == frozen
    rig.set_camera_fault("none")
    wait_until(lambda: _snapshot(url)[1] != frozen, what="fresh frames after the freeze")


def test_fault_schedule_runs_on_the_rigs_clock() -> None:
    faults = [parse_fault("serial_stop:left@0.3-0.8"), parse_fault("motor_error:right@0.2")]
    rig = SimRig(load_scenario("env1"), rig_config(camera_enabled=False), faults=faults)
    with rig:
        wait_until(lambda: len(rig.fault_log) == 3, what="three scheduled switches")
        assert rig.odrive.snapshot()["axes"][1]["axis_error"] != 0
    (t_err, err, on_err), (t_on, stop_on, on), (t_off, stop_off, off) = rig.fault_log
    assert (err, on_err) == ("motor_error:right=0x40@0.2", True) and t_err >= 0.2
    assert (stop_on, on) == ("serial_stop:left@0.3-0.8", True) and 0.3 <= t_on < 0.8
    assert (stop_off, off) == (stop_on, False) and t_off >= 0.8


def test_truth_is_a_json_ready_snapshot(rig: SimRig) -> None:
    truth = rig.truth()
    document = json.loads(json.dumps(truth.as_dict()))
    assert document["pose"] == pytest.approx([2.0, 2.0, math.pi / 4], abs=1e-3)
    assert document["collided"] is False and document["collision_time"] is None
    assert document["goal_distance"] == pytest.approx(truth.goal_distance)
    assert document["min_clearance"] > 0.0 and document["goal_reached_time"] is None
    assert rig.ports()["can"] == {"interface": "virtual", "channel": rig.can_bus[1], "node_ids": [0, 1]}
