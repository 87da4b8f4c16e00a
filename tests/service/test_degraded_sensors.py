"""A degraded sensor (hal.health: data arrives but is doubted) gets its kind's stale policy."""

from __future__ import annotations

from hal.health import Health, HealthState
from hal.ultrasonic import UltrasonicConfig, UltrasonicDriver, UltrasonicSensorConfig, encode_frame
from robotd.description import MountPose
from robotd.service.config import SafetyConfig, StalePolicy
from robotd.service.safety import Limits, StaleSensors


def test_degraded_ultrasonic_is_slowed_like_a_stale_one() -> None:
    cfg = SafetyConfig(ultrasonic=StalePolicy(max_age=0.5, action="slow", speed_cap=0.2))
    stale = StaleSensors(cfg, camera_enabled=False)
    limits = Limits()
    stale.evaluate({"front": 0.05}, None, 0.01, limits, degraded={"ultrasonic.front": "frozen at 0.600 m"})
    assert limits.cap == 0.2 and "ultrasonic.front degraded: frozen at 0.600 m" in limits.reason
    fresh = Limits()
    stale.evaluate({"front": 0.05}, None, 0.01, fresh)
    assert fresh.cap is None and not fresh.hold


def test_degraded_camera_gets_the_camera_policy_only_when_the_camera_is_used() -> None:
    cfg = SafetyConfig(camera=StalePolicy(max_age=1.0, action="stop", speed_cap=0.0))
    on, off = Limits(), Limits()
    StaleSensors(cfg, camera_enabled=True).evaluate({}, 0.01, 0.01, on, degraded={"camera": "frames rejected"})
    StaleSensors(cfg, camera_enabled=False).evaluate({}, None, 0.01, off, degraded={"camera": "frames rejected"})
    assert on.hold and not off.hold


def test_the_driver_reports_what_the_policy_needs() -> None:
    """UltrasonicDriver.degraded() names the sensors by the names StaleSensors uses."""
    sensor = UltrasonicSensorConfig(name="front", mount=MountPose(x=0.375, y=0.0))
    drv = UltrasonicDriver(UltrasonicConfig(sensors=[sensor]), clock=lambda: 0.0)
    drv.ports["front"].feed(encode_frame(1000), now=0.0)
    assert drv.degraded(now=0.0) == {}
    drv.cross_check({"front": "the camera saw an obstacle at 0.8 m in its cone"})
    limits = Limits()
    StaleSensors(SafetyConfig(), camera_enabled=False).evaluate(
        {"front": 0.0}, None, 0.0, limits, degraded=drv.degraded(now=0.0)
    )
    assert limits.cap == SafetyConfig().ultrasonic.speed_cap
    assert drv.ports["front"].health.state(0.0) == HealthState.DEGRADED
    assert Health("x", 1.0).state(0.0) == HealthState.DOWN
