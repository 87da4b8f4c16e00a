"""The ultrasonic driver against the twin over real ptys, with faults switched on at run time."""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable, Coroutine
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from firmware_sim.ultrasonic_twin import UltrasonicTwin
from hal.ultrasonic import UltrasonicConfig, UltrasonicDriver, paper_layout


class BoxScene:
    """The robot inside walls [0, W] x [0, H]."""

    def __init__(self, pose: tuple[float, float, float], size: tuple[float, float]) -> None:
        self.robot_pose = np.array(pose, dtype=float)
        self.size = size

    def raycast(self, origins: np.ndarray, angles: np.ndarray, max_range: float) -> np.ndarray:
        d = np.stack([np.cos(angles), np.sin(angles)], axis=1)
        best = np.full(len(angles), np.inf)
        with np.errstate(divide="ignore", invalid="ignore"):
            for axis, size in enumerate(self.size):
                t = (np.where(d[:, axis] > 0, size, 0.0) - origins[:, axis]) / d[:, axis]
                best = np.where((t >= 0) & (t < best), t, best)
        return np.where(best <= max_range, best, np.inf)


async def wait_until(cond: Callable[[], bool], timeout: float = 5.0) -> None:
    loop = asyncio.get_running_loop()
    end = loop.time() + timeout
    while not cond():
        if loop.time() > end:
            raise AssertionError("condition not reached before the timeout")
        await asyncio.sleep(0.01)


def run(coro: Coroutine[Any, Any, None]) -> None:
    asyncio.run(asyncio.wait_for(coro, 30.0))


# Robot at (5, 2) facing +x in a 7 m x 5 m box: front sensors 1.625 m from x = 7; the right sensor
# (y = -0.2 on the body) 1.8 m from y = 0; the left one 2.8 m from y = 5.
EXPECTED = {"front_left": 1.625, "front_right": 1.625, "left": 2.8, "right": 1.8}


def setup(tmp_path: Path, **cfg: Any) -> tuple[UltrasonicTwin, UltrasonicDriver]:
    sensors = [s.model_copy(update={"stale_after": 0.3}) for s in paper_layout()]
    twin = UltrasonicTwin(BoxScene((5.0, 2.0, 0.0), (7.0, 5.0)), sensors, rate_hz=25.0, link_dir=tmp_path, seed=7)
    base = UltrasonicConfig(sensors=sensors, reopen_initial=0.02, reopen_max=0.1, **cfg)
    return twin, UltrasonicDriver(base.with_ports(twin.ports))


def test_driver_reads_the_twin_within_a_centimetre(tmp_path: Path) -> None:
    async def body() -> None:
        twin, drv = setup(tmp_path)
        drv.start()
        twin.start()
        try:
            await wait_until(lambda: all(p.health.counters["updates"] >= 5 for p in drv.ports.values()))
            ranges = drv.ranges()
            for name, expected in EXPECTED.items():
                assert ranges[name] == pytest.approx(expected, abs=0.0105), name
            assert all(h["state"] == "ok" for h in drv.health_snapshot())
            assert all(h["counters"].get("bad_checksum", 0) == 0 for h in drv.health_snapshot())
        finally:
            await twin.stop()
            await drv.shutdown()
            twin.close()

    run(body())


def test_faults_switched_on_at_run_time(tmp_path: Path) -> None:
    async def body() -> None:
        twin, drv = setup(tmp_path)
        drv.start()
        twin.start()
        ports = drv.ports
        try:
            await wait_until(lambda: all(p.latest is not None for p in ports.values()))

            # line noise and corrupted frames on the left sensor: counted, readings stay right
            twin.faults["left"].garbage_rate = 0.5
            twin.faults["left"].bad_checksum_rate = 0.3
            twin.faults["left"].split_rate = 0.5
            left = ports["left"].health.counters
            await wait_until(lambda: left["bad_checksum"] >= 3 and left["skipped_bytes"] >= 10)
            n = left["updates"]
            await wait_until(lambda: left["updates"] >= n + 5)
            assert ports["left"].latest is not None
            assert ports["left"].latest.range_m == pytest.approx(2.8, abs=0.0105)

            # a sensor stuck at 0.555 m
            twin.faults["front_left"].stuck_mm = 555
            await wait_until(lambda: ports["front_left"].latest.raw_mm == 555)
            assert drv.ranges()["front_left"] == pytest.approx(0.555)

            # a sensor that stops: stale (nan for perception), port still open
            twin.faults["right"].stopped = True
            await wait_until(lambda: ports["right"].health.state() == "stale")
            assert math.isnan(drv.ranges()["right"])
            assert ports["right"].is_open
            twin.faults["right"].stopped = False
            await wait_until(lambda: ports["right"].health.state() == "ok")

            # the front-right adapter is unplugged and comes back under the same link
            twin.unplug("front_right")
            await wait_until(lambda: ports["front_right"].health.state() == "fault")
            assert ports["front_right"].health.counters["read_errors"] == 1
            twin.replug("front_right")
            n = ports["front_right"].health.counters["updates"]
            await wait_until(lambda: ports["front_right"].health.counters["updates"] > n + 2)
            assert ports["front_right"].health.fault is None
            assert drv.ranges()["front_right"] == pytest.approx(1.625, abs=0.0105)

            # a stream that starts mid-frame after the reconnection costs skipped bytes only
            skipped = ports["front_left"].health.counters["skipped_bytes"]
            twin.faults["front_left"].stuck_mm = None
            twin.faults["front_left"].start_mid_frame = True
            await wait_until(lambda: ports["front_left"].health.counters["skipped_bytes"] > skipped)
            await wait_until(lambda: ports["front_left"].latest.raw_mm != 555)
            assert ports["front_left"].latest.range_m == pytest.approx(1.625, abs=0.0105)
        finally:
            await twin.stop()
            await drv.shutdown()
            twin.close()

    run(body())


def test_in_process_bytes_take_the_same_parsing_path(tmp_path: Path) -> None:
    # a simulator can hand the twin's bytes to the driver's ports without ptys (simulated time)
    sensors = paper_layout()
    twin = UltrasonicTwin(BoxScene((5.0, 2.0, 0.0), (7.0, 5.0)), sensors, open_ptys=False, seed=1)
    drv = UltrasonicDriver(UltrasonicConfig(sensors=sensors))
    for step in range(3):
        t = 0.1 * step
        for name, data in twin.frames().items():
            drv.ports[name].feed(data, now=t)
    ranges = drv.ranges(now=0.2)
    for name, expected in EXPECTED.items():
        assert ranges[name] == pytest.approx(expected, abs=0.0105), name
