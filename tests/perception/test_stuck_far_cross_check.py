"""A sensor stuck at "nothing in range" while the robot drives towards an obstacle the camera
located: the A02YYUW stream on real ptys through the driver, the perception pipeline's
cross-check, and back into the driver's health (the daemon's path, without the daemon)."""

from __future__ import annotations

import asyncio
import math

import numpy as np

from hal.health import HealthState
from hal.ultrasonic import UltrasonicConfig, UltrasonicDriver, encode_frame, paper_layout
from robotd.perception.pipeline import PerceptionParams, PerceptionPipeline
from tests.hal.test_ultrasonic_driver import RawPty, wait_until

DT = 0.1  # control and sensor period [s]
SPEED = 0.5  # the robot drives along +x [m/s]
OBSTACLE = (3.0, 0.9)  # centre [m], world frame: inside front_left's cone (15 deg left, +-15 deg)
RADIUS = 0.3


class Clock:
    def __init__(self) -> None:
        self.t = 50.0

    def __call__(self) -> float:
        return self.t


def near_side(centre: tuple[float, float], radius: float, viewpoint: tuple[float, float]) -> np.ndarray:
    """The camera's floor points: the half of the circle that faces the viewpoint."""
    c = np.asarray(centre, dtype=float)
    towards = math.atan2(viewpoint[1] - c[1], viewpoint[0] - c[0])
    a = towards + np.linspace(-math.radians(70), math.radians(70), 31)
    return c + radius * np.column_stack([np.cos(a), np.sin(a)])


def test_a_sensor_stuck_far_contradicts_the_track_the_camera_located() -> None:
    lines = {s.name: RawPty() for s in paper_layout()}
    clock = Clock()
    sensors = [s.model_copy(update={"port": lines[s.name].path}) for s in paper_layout()]
    pp = PerceptionPipeline(PerceptionParams(), sensors=sensors)
    doubted: list[bool] = []

    async def cycle(k: int, mm: dict[str, int], camera: bool, drv: UltrasonicDriver) -> dict[str, float]:
        """One control cycle: every sensor sends one frame, the driver reads it off its pty."""
        clock.t = 50.0 + k * DT
        counts = {n: p.health.counters["updates"] for n, p in drv.ports.items()}
        for name, line in lines.items():
            line.write(encode_frame(mm.get(name, 5000)))
        await wait_until(lambda: all(p.health.counters["updates"] > counts[n] for n, p in drv.ports.items()))
        pose = np.array([SPEED * k * DT, 0.0, 0.0])
        drv.motion(clock.t, SPEED, 0.0)
        ranges = drv.ranges(clock.t)
        view = (pose[0] + 0.25, 0.0)
        points = near_side(OBSTACLE, RADIUS, view) if camera else None
        pp.update(clock.t, pose, ranges, points)
        drv.cross_check(pp.doubts)
        doubted.append(drv.ports["front_left"].health.state(clock.t) == HealthState.DEGRADED)
        return ranges

    async def body() -> None:
        drv = UltrasonicDriver(UltrasonicConfig(sensors=sensors), clock=clock)
        drv.start()
        try:
            # Every sensor is stuck at 5000 mm ("nothing in range", beyond max_range 4 m) from the
            # start. The camera sees the obstacle twice (two frames: not enough for its own
            # cross-check, which wants 3 camera cycles in a row), then delivers no more frames.
            for k in range(2):
                await cycle(k, {}, True, drv)
            assert not any(doubted)
            k = 2
            while not doubted[-1] and k < 12:
                ranges = await cycle(k, {}, False, drv)
                assert math.isinf(ranges["front_left"]) or doubted[-1]
                k += 1
            assert doubted[-1], "front_left answered 'nothing in range' with a located obstacle in its cone"
            reason = drv.ports["front_left"].health.degraded_reason(clock.t) or ""
            assert "located" in reason and "nothing in range" in reason
            assert math.isnan(drv.ranges(clock.t)["front_left"])  # a doubted sensor shows no free space
            assert not any(drv.ports[n].health.state(clock.t) == HealthState.DEGRADED
                           for n in ("front_right", "left", "right"))
            # Doubted, its "nothing" reads as no information: that must not clear the doubt.
            for j in range(k, k + 5):
                await cycle(j, {}, False, drv)
            assert all(doubted[k:])
            # The fault clears: the sensor echoes the obstacle where the track says it is.
            x_sensor = SPEED * (k + 5) * DT + 0.375
            echo = math.hypot(OBSTACLE[0] - x_sensor, OBSTACLE[1] - 0.1) - RADIUS
            await cycle(k + 5, {"front_left": round(echo * 1000)}, False, drv)
            assert not doubted[-1]
        finally:
            await drv.shutdown()

    try:
        asyncio.run(asyncio.wait_for(body(), 30.0))
    finally:
        for line in lines.values():
            line.close()
