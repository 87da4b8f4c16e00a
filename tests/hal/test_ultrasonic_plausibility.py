"""Plausibility of ultrasonic readings: the driver's path (UltrasonicPort.feed) with a fake clock."""

from __future__ import annotations

import math
import random

import pytest
from pydantic import ValidationError

from hal.health import HealthState
from hal.ultrasonic import (
    PlausibilityParams,
    UltrasonicConfig,
    UltrasonicDriver,
    UltrasonicPort,
    UltrasonicSensorConfig,
    checksum,
    encode_frame,
)
from robotd.description import MountPose

DT = 0.1  # the sensor's frame period [s]


def sensor(**kw: object) -> UltrasonicSensorConfig:
    return UltrasonicSensorConfig(name="front", port=None, mount=MountPose(x=0.375, y=0.0, yaw=0.0), **kw)


def stream(port: UltrasonicPort, values_mm: list[int], t0: float = 0.0, v: float = 0.0, w: float = 0.0) -> float:
    """Feed one frame per period (with the robot's twist before each); returns the last time."""
    t = t0
    for mm in values_mm:
        port.motion(t, v, w)
        port.feed(encode_frame(mm), now=t)
        t += DT
    return t - DT


def test_compensating_checksum_error_is_caught_by_plausibility() -> None:
    # 2245 mm = FF 08 C5 CC and 2500 mm = FF 09 C4 CC: one byte +1, the next -1, same SUM
    assert checksum(0x08, 0xC5) == checksum(0x09, 0xC4)
    port = UltrasonicPort(sensor())
    stream(port, [2245, 2245, 2500, 2245, 2245])
    assert port.latest is not None and port.latest.raw_mm == 2245
    assert port.health.counters["rejected_implausible"] == 1
    assert port.health.counters["held"] == 1


def test_a_real_step_away_is_confirmed_one_frame_later() -> None:
    port = UltrasonicPort(sensor())
    t = stream(port, [1000, 1000, 3000])
    assert port.latest is not None and port.latest.raw_mm == 1000  # held, not yet believed
    stream(port, [3005], t0=t + DT)
    assert port.latest.raw_mm == 3005
    assert port.health.counters["rejected_implausible"] == 0


def test_a_turning_sensor_is_not_judged_for_jumps() -> None:
    # turning in place at 1 rad/s, the beam leaves a disc's edge (2.2 m) for the wall behind (3.4 m,
    # then farther): other surfaces, not a lie; held back, the range from before the turn would be
    # placed along the turned beam
    turning = UltrasonicPort(sensor())
    stream(turning, [2200, 2200, 3400, 3600, 3900], w=1.0)
    assert turning.latest is not None and turning.latest.raw_mm == 3900
    assert turning.checker.counters["held"] == 0 and turning.health.counters["rejected_implausible"] == 0
    still = UltrasonicPort(sensor())  # the same ranges without the turn: every step away is doubted
    stream(still, [2200, 2200, 3400, 3600, 3900])
    assert still.latest is not None and still.latest.raw_mm == 2200
    assert still.checker.counters["held"] == 3 and still.health.counters["rejected_implausible"] == 2
    slow = UltrasonicPort(sensor())  # turning slower than jump_max_turn per frame: judged
    stream(slow, [2200, 2200, 3400], w=0.2)
    assert slow.latest is not None and slow.latest.raw_mm == 2200


def test_a_step_towards_is_passed_at_once_and_a_spike_is_counted() -> None:
    port = UltrasonicPort(sensor())
    stream(port, [2000, 2000, 800])
    assert port.latest is not None and port.latest.raw_mm == 800  # the safe side: believed at once
    stream(port, [2000, 2000], t0=0.3)
    assert port.checker.counters["spikes"] == 1


def test_one_far_frame_does_not_clear_an_echo() -> None:
    port = UltrasonicPort(sensor())
    stream(port, [1200, 1200, 5000, 1200])  # 5 m: beyond max_range, "nothing in range"
    assert port.latest is not None and port.latest.raw_mm == 1200
    assert port.health.counters["rejected_implausible"] == 1
    stream(port, [5000, 5000], t0=0.4)  # confirmed: now nothing is in range
    assert port.latest is not None and port.latest.status == "beyond_max"


def test_value_frozen_while_moving_degrades_and_stationary_does_not() -> None:
    still = UltrasonicPort(sensor())
    stream(still, [600] * 20)
    assert still.health.state(2.0) == HealthState.OK
    moving = UltrasonicPort(sensor())
    t = stream(moving, [600] * 20, v=0.5)
    assert moving.health.state(t) == HealthState.DEGRADED
    assert "frozen at 0.600 m" in (moving.health.degraded_reason(t) or "")
    assert moving.health.snapshot(t)["state"] == "degraded"
    turning = UltrasonicPort(sensor())
    t = stream(turning, [600] * 20, w=0.5)
    assert turning.health.state(t) == HealthState.DEGRADED


def test_noisy_values_while_moving_are_not_frozen() -> None:
    rng = random.Random(1)
    port = UltrasonicPort(sensor())
    t = stream(port, [1500 + rng.randint(-10, 10) for _ in range(50)], v=0.5, w=0.3)
    assert port.health.state(t) == HealthState.OK
    assert port.checker.counters["frozen_runs"] == 0


def test_garbage_rate_degrades_and_recovers() -> None:
    rng = random.Random(2)
    port = UltrasonicPort(sensor())
    t = 0.0
    for _ in range(20):  # half of the bytes are garbage (no 0xFF among them)
        port.feed(bytes(rng.randrange(0, 0xFF) for _ in range(4)) + encode_frame(1500), now=t)
        t += DT
    assert port.health.state(t) == HealthState.DEGRADED
    assert "garbage" in (port.health.degraded_reason(t) or "")
    for _ in range(30):
        port.feed(encode_frame(1500), now=t)
        t += DT
    assert port.health.state(t - DT) == HealthState.OK


def test_checksum_error_rate_degrades() -> None:
    port = UltrasonicPort(sensor())
    t = 0.0
    for k in range(20):
        frame = bytearray(encode_frame(1500))
        if k % 2:
            frame[3] ^= 0x01
        port.feed(bytes(frame), now=t)
        t += DT
    assert port.health.counters["bad_checksum"] == 10
    assert "bad checksum" in (port.health.degraded_reason(t) or "")


def test_degraded_sensor_shows_no_free_space_but_keeps_echoes() -> None:
    clock = [0.0]
    drv = UltrasonicDriver(UltrasonicConfig(sensors=[sensor()]), clock=lambda: clock[0])
    port = drv.ports["front"]
    port.feed(encode_frame(5000), now=0.0)
    assert drv.ranges(now=0.0)["front"] == math.inf
    drv.cross_check({"front": "the camera disagrees"})
    assert drv.ranges(now=0.0)["front"] != drv.ranges(now=0.0)["front"]  # nan: no information
    assert drv.degraded(now=0.0) == {"ultrasonic.front": "the camera disagrees"}
    port.feed(encode_frame(5000), now=0.05)
    drv.cross_check({})
    assert drv.ranges(now=0.05)["front"] == math.inf
    drv.cross_check({"front": "x"})
    stream(port, [5000, 1000], t0=0.1)
    assert drv.ranges(now=0.2)["front"] == pytest.approx(1.0)


def test_plausibility_can_be_switched_off() -> None:
    port = UltrasonicPort(sensor(), plausibility=PlausibilityParams(enabled=False))
    stream(port, [2245, 2500])
    assert port.latest is not None and port.latest.raw_mm == 2500


@pytest.mark.parametrize("field", ["x", "y", "yaw"])
@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_mount_is_a_config_error(field: str, bad: float) -> None:
    mount = {"x": 0.3, "y": 0.0, "yaw": 0.0, field: bad}
    with pytest.raises(ValidationError, match=field):
        UltrasonicSensorConfig(name="front", mount=MountPose(**mount))


def test_non_finite_range_is_a_config_error() -> None:
    with pytest.raises(ValidationError, match="max_range"):
        sensor(max_range=math.nan)
