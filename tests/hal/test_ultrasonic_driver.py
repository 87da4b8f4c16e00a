"""The ultrasonic driver on real ptys fed by the test: clean, shifted, corrupted and silent streams,
range limits, staleness, ports that are missing, wrong or vanish, and the configuration."""

from __future__ import annotations

import asyncio
import contextlib
import math
import os
import pty
import tty
from collections.abc import Callable, Coroutine
from pathlib import Path
from typing import Any

import pytest
from pydantic import ValidationError

from hal.ultrasonic import (
    PlausibilityParams,
    UltrasonicConfig,
    UltrasonicDriver,
    UltrasonicPort,
    UltrasonicSensorConfig,
    encode_frame,
)
from robotd.description import MountPose


class RawPty:
    """A pty whose master the test writes, as a sensor would."""

    def __init__(self, link: Path | None = None) -> None:
        self.master, self.slave = pty.openpty()
        tty.setraw(self.slave)
        self.path = os.ttyname(self.slave)
        self.link = link
        if link is not None:
            link.symlink_to(self.path)

    def write(self, data: bytes) -> None:
        os.write(self.master, data)

    def close(self) -> None:
        for fd in (self.master, self.slave):
            with contextlib.suppress(OSError):
                os.close(fd)
        if self.link is not None and self.link.is_symlink():
            self.link.unlink()


class FakeClock:
    def __init__(self, t: float = 100.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def sensor(port: str | None, **kw: Any) -> UltrasonicSensorConfig:
    return UltrasonicSensorConfig(name="front", port=port, mount=MountPose(x=0.375, y=0.0), **kw)


async def wait_until(cond: Callable[[], bool], timeout: float = 3.0) -> None:
    loop = asyncio.get_running_loop()
    end = loop.time() + timeout
    while not cond():
        if loop.time() > end:
            raise AssertionError("condition not reached before the timeout")
        await asyncio.sleep(0.005)


def run(coro: Coroutine[Any, Any, None]) -> None:
    asyncio.run(asyncio.wait_for(coro, 20.0))


@pytest.fixture
def line() -> Any:
    p = RawPty()
    yield p
    p.close()


def test_clean_stream_gives_metres(line: RawPty) -> None:
    async def body() -> None:
        port = UltrasonicPort(sensor(line.path))
        port.start()
        try:
            assert port.is_open and port.health.fault is None
            line.write(encode_frame(1953) + encode_frame(1200))
            await wait_until(lambda: port.health.counters["updates"] == 2)
            r = port.latest
            assert r is not None and r.status == "ok"
            assert r.range_m == pytest.approx(1.2)
            assert r.raw_mm == 1200
            assert port.health.state() == "ok"
        finally:
            port.close()

    run(body())


def test_stream_joined_mid_frame(line: RawPty) -> None:
    async def body() -> None:
        port = UltrasonicPort(sensor(line.path), plausibility=PlausibilityParams(enabled=False))  # the parser alone
        port.start()
        try:
            line.write(encode_frame(1953)[2:] + encode_frame(700) + encode_frame(800))
            await wait_until(lambda: port.health.counters["updates"] == 2)
            assert port.latest is not None and port.latest.raw_mm == 800
            assert port.health.counters["skipped_bytes"] == 2
            assert port.health.counters["bad_checksum"] == 0
        finally:
            port.close()

    run(body())


def test_corrupted_stream_is_counted_and_dropped(line: RawPty) -> None:
    async def body() -> None:
        # the parser's path alone: the jumps of this stream are the plausibility checker's (test_ultrasonic_plausibility)
        port = UltrasonicPort(sensor(line.path), plausibility=PlausibilityParams(enabled=False))
        port.start()
        try:
            bad = bytearray(encode_frame(3000))
            bad[3] ^= 0x40
            line.write(encode_frame(1000) + bytes(bad) + b"\x01\x02\x03" + encode_frame(1500))
            # split the last frame across two writes
            line.write(encode_frame(2500)[:1])
            await asyncio.sleep(0.02)
            line.write(encode_frame(2500)[1:])
            await wait_until(lambda: port.health.counters["updates"] == 3)
            c = port.health.counters
            assert c["bad_checksum"] == 1
            assert c["skipped_bytes"] == 3 + 3  # the bad frame's body, then the three garbage bytes
            assert port.latest is not None and port.latest.raw_mm == 2500
        finally:
            port.close()

    run(body())


def test_silent_sensor_is_down_then_stale() -> None:
    clock = FakeClock()
    port = UltrasonicPort(sensor("/nonexistent", stale_after=0.5), clock=clock)
    assert port.health.state(clock.t) == "down"
    port.feed(encode_frame(1000))
    assert port.health.state(clock.t) == "ok"
    assert port.fresh() is not None
    clock.t += 0.6
    assert port.health.state(clock.t) == "stale"
    assert port.fresh() is None


def test_silence_on_a_real_port_keeps_the_port_open_and_goes_stale(line: RawPty) -> None:
    async def body() -> None:
        clock = FakeClock()
        drv = UltrasonicDriver(UltrasonicConfig(sensors=[sensor(line.path)]), clock=clock)
        drv.start()
        try:
            line.write(encode_frame(1000))
            await wait_until(lambda: drv.ports["front"].health.counters["updates"] == 1)
            assert drv.ranges() == {"front": pytest.approx(1.0)}
            clock.t += 1.0  # a second of silence
            assert math.isnan(drv.ranges()["front"])
            assert drv.health_snapshot()[0]["state"] == "stale"
            assert drv.ports["front"].is_open
        finally:
            await drv.shutdown()

    run(body())


@pytest.mark.parametrize(
    ("mm", "status", "range_m", "perception"),
    [
        (199, "below_min", None, math.nan),
        (200, "ok", 0.2, 0.2),
        (4000, "ok", 4.0, 4.0),
        (4001, "beyond_max", None, math.inf),
        (0, "below_min", None, math.nan),
        (65535, "beyond_max", None, math.inf),
    ],
)
def test_out_of_range_means_nothing_in_range(mm: int, status: str, range_m: float | None, perception: float) -> None:
    port = UltrasonicPort(sensor(None, min_range=0.2, max_range=4.0))
    (r,) = port.feed(encode_frame(mm), now=1.0)
    assert r.status == status
    assert r.range_m == (None if range_m is None else pytest.approx(range_m))
    if math.isnan(perception):
        assert math.isnan(r.perception_range)
    else:
        assert r.perception_range == pytest.approx(perception)
    assert port.health.counters[status] == (1 if status != "ok" else 0)


def test_missing_port_is_a_fault_retried_with_growing_back_off(tmp_path: Path) -> None:
    async def body() -> None:
        port = UltrasonicPort(sensor(str(tmp_path / "ttyUSB9")), reopen_initial=0.01, reopen_max=0.04)
        port.start()
        try:
            assert not port.is_open
            assert port.health.state() == "fault"
            assert "ttyUSB9" in (port.health.fault or "")
            await wait_until(lambda: port.health.counters["open_failures"] >= 4)
            assert port.reopen_delay == pytest.approx(0.04)  # doubled, then capped
        finally:
            port.close()
        failures = port.health.counters["open_failures"]
        await asyncio.sleep(0.1)
        assert port.health.counters["open_failures"] == failures  # no retries after close

    run(body())


def test_a_regular_file_is_not_a_serial_port(tmp_path: Path) -> None:
    path = tmp_path / "not-a-tty"
    path.write_bytes(encode_frame(1000) * 4)

    async def body() -> None:
        port = UltrasonicPort(sensor(str(path)), reopen_initial=5.0)
        port.start()
        try:
            assert not port.is_open
            assert port.health.counters["open_failures"] == 1
            assert port.health.fault is not None and "not-a-tty" in port.health.fault
            assert port.latest is None
        finally:
            port.close()

    run(body())


def test_unconfigured_port_reports_why() -> None:
    async def body() -> None:
        port = UltrasonicPort(sensor(None))
        port.start()
        assert port.health.fault == "no port configured"
        port.close()
        port.close()  # idempotent

    run(body())


def test_unplugged_device_is_reopened_when_it_returns(tmp_path: Path) -> None:
    link = tmp_path / "by-id-front"

    async def body() -> None:
        first = RawPty(link)
        port = UltrasonicPort(sensor(str(link)), reopen_initial=0.02, reopen_max=0.05)
        port.start()
        second: RawPty | None = None
        try:
            first.write(encode_frame(1111))
            await wait_until(lambda: port.health.counters["updates"] == 1)
            first.close()  # unplug: the slave reports EIO / hang-up, the symlink disappears
            await wait_until(lambda: port.health.counters["read_errors"] == 1)
            assert port.health.state() == "fault"
            await wait_until(lambda: port.health.counters["open_failures"] >= 1)
            second = RawPty(link)  # plugged back in under the same name
            await wait_until(lambda: port.is_open)
            second.write(encode_frame(2222))
            await wait_until(lambda: port.health.counters["updates"] == 2)
            assert port.latest is not None and port.latest.raw_mm == 2222
            assert port.health.fault is None
            assert port.health.counters["opens"] == 2
        finally:
            port.close()
            if second is not None:
                second.close()

    run(body())


def test_a_flood_of_random_bytes_does_not_stop_the_driver(line: RawPty) -> None:
    async def body() -> None:
        port = UltrasonicPort(sensor(line.path), read_chunk=512)
        port.start()
        try:
            flood = os.urandom(3000)
            for i in range(0, len(flood), 1000):
                line.write(flood[i : i + 1000])
                await asyncio.sleep(0.005)
            line.write(b"\x00\x00\x00" + encode_frame(3333) * 3)
            await wait_until(lambda: port.latest is not None and port.latest.raw_mm == 3333)
            assert port.is_open
            c = port.health.counters
            assert c["skipped_bytes"] + c["bad_checksum"] > 0
        finally:
            port.close()

    run(body())


def test_driver_reads_every_sensor_of_its_config(tmp_path: Path) -> None:
    lines = {name: RawPty() for name in ("a", "b")}

    async def body() -> None:
        cfg = UltrasonicConfig(
            sensors=[
                UltrasonicSensorConfig(name=n, port=p.path, mount=MountPose(x=0.0, y=0.0)) for n, p in lines.items()
            ]
        )
        async with UltrasonicDriver(cfg) as drv:
            lines["a"].write(encode_frame(500))
            lines["b"].write(encode_frame(4400))
            await wait_until(lambda: all(r is not None for r in drv.readings().values()))
            ranges = drv.ranges()
            assert ranges["a"] == pytest.approx(0.5)
            assert ranges["b"] == math.inf
            assert [h["name"] for h in drv.health_snapshot()] == ["ultrasonic.a", "ultrasonic.b"]

    try:
        run(body())
    finally:
        for p in lines.values():
            p.close()


# ---------------------------------------------------------------- configuration


def test_config_rejects_unknown_keys_by_name() -> None:
    with pytest.raises(ValidationError, match="max_rnage"):
        UltrasonicSensorConfig.model_validate({"name": "x", "mount": {"x": 0, "y": 0}, "max_rnage": 3})


def test_config_rejects_inverted_range() -> None:
    with pytest.raises(ValidationError, match="min_range"):
        sensor(None, min_range=2.0, max_range=1.0)


def test_config_rejects_duplicate_names() -> None:
    with pytest.raises(ValidationError, match="front"):
        UltrasonicConfig(sensors=[sensor(None), sensor(None)])


def test_default_layout_is_four_sensors_front_and_sides() -> None:
    cfg = UltrasonicConfig()
    assert [s.name for s in cfg.sensors] == ["front_left", "front_right", "left", "right"]
    assert all(s.min_range == 0.2 and s.max_range == 4.0 for s in cfg.sensors)
    yaws = [s.mount.yaw for s in cfg.sensors]
    assert yaws[2] == pytest.approx(math.pi / 2) and yaws[3] == pytest.approx(-math.pi / 2)
    ported = cfg.with_ports({"left": "/dev/ttyUSB2"})
    assert [s.port for s in ported.sensors] == [None, None, "/dev/ttyUSB2", None]
    with pytest.raises(ValueError, match="nosuch"):
        cfg.with_ports({"nosuch": "/dev/null"})


def test_component_contract(line: RawPty) -> None:
    import gc
    import warnings

    from hal.component import Lifecycle, LifecycleError

    async def body() -> None:
        drv = UltrasonicDriver(UltrasonicConfig(sensors=[sensor(line.path)]))
        assert drv.state().lifecycle == Lifecycle.UNCONFIGURED
        await drv.configure()
        assert drv.ports["front"].is_open and drv.lifecycle == Lifecycle.INACTIVE
        await drv.activate()
        await drv.deactivate()
        await drv.cleanup()  # closed, and configurable again in place
        assert not drv.ports["front"].is_open and drv.lifecycle == Lifecycle.UNCONFIGURED
        await drv.configure()
        assert drv.ports["front"].is_open
        with pytest.raises(LifecycleError, match="configure"):
            await drv.configure()
        await drv.shutdown()
        await drv.shutdown()  # idempotent
        assert drv.lifecycle == Lifecycle.FINALIZED and not drv.ports["front"].is_open
        assert "ultrasonic.front" in drv.state().health

        other = UltrasonicSensorConfig(name="other", port=line.path, mount=MountPose(x=0.375, y=0.0))
        leaked = UltrasonicDriver(UltrasonicConfig(sensors=[other]))
        await leaked.configure()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            leaked._close_ports()  # the port itself is closed; only the driver was never shut down
            del leaked
            gc.collect()
        assert any(issubclass(w.category, ResourceWarning) for w in caught)

    run(body())
