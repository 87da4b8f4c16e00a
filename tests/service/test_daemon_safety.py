"""The daemon's safety decisions as pure functions: stale-sensor policies, motor faults read from
wheel states, and the shaping of the final wheel command."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hal.motors.base import MotorsState, WheelState
from robotd.service.config import SafetyConfig, StalePolicy
from robotd.service.safety import Limits, MotorFaultMonitor, StaleChange, StaleSensors, cap_wheels, shape_command


def _wheel(node: int, *, state: str = "CLOSED_LOOP_CONTROL", errors: tuple[str, ...] = (), hb: float = 0.05) -> WheelState:
    return WheelState(node, 0.0, 0.0, state, 8, 1 if errors else 0, errors, hb, 0.01)


def _motors(lifecycle: str = "active", left: WheelState | None = None, right: WheelState | None = None,
            fault: str | None = None) -> MotorsState:
    return MotorsState(lifecycle, left or _wheel(0), right or _wheel(1), (0.0, 0.0), {"state": "ok", "fault": fault})


def test_stale_policies_slow_or_stop_and_report_changes_once() -> None:
    cfg = SafetyConfig(ultrasonic=StalePolicy(max_age=0.5, action="slow", speed_cap=0.2),
                       camera=StalePolicy(max_age=1.0, action="stop"))
    stale = StaleSensors(cfg, camera_enabled=True)
    limits = Limits()
    changes = stale.evaluate({"left": 0.1, "right": 0.8}, camera_age=0.2, encoder_age=0.01, limits=limits)
    assert [(c.component, c.stale) for c in changes] == [("ultrasonic.right", True)]
    assert not limits.hold and limits.cap == 0.2 and "ultrasonic.right stale (0.80 s old)" in limits.reason
    again = Limits()
    changes = stale.evaluate({"left": 0.1, "right": 0.9}, camera_age=math.inf, encoder_age=0.01, limits=again)
    assert changes == [StaleChange("camera", True, math.inf, "stop")]  # right is still stale: no repeat
    assert again.hold and "camera stale (never heard)" in again.reason
    back = Limits()
    recovered = stale.evaluate({"left": 0.1, "right": 0.1}, camera_age=0.1, encoder_age=math.nan, limits=back)
    kinds = {(c.component, c.stale) for c in recovered}
    assert kinds == {("ultrasonic.right", False), ("camera", False), ("encoders", True)}  # NaN age: stale
    assert back.hold  # encoders stop by default


def test_camera_not_used_is_never_stale() -> None:
    stale = StaleSensors(SafetyConfig(), camera_enabled=False)
    limits = Limits()
    assert stale.evaluate({}, camera_age=math.inf, encoder_age=0.0, limits=limits) == []
    assert not limits.hold and limits.cap is None


def test_the_smallest_cap_wins() -> None:
    limits = Limits()
    limits.slow(0.3, "a")
    limits.slow(0.1, "b")
    limits.slow(0.2, "c")
    assert limits.cap == 0.1 and limits.reason == "speed capped at 0.1 m/s: a; b; c"


def test_motor_faults_from_wheel_states() -> None:
    mon = MotorFaultMonitor(heartbeat_timeout=0.3)
    assert mon.evaluate(_motors()) == ("", True, False)
    reason, comm_ok, lost = mon.evaluate(_motors(left=_wheel(0, hb=0.42)))
    assert reason == "heartbeat lost: left (node 0) silent for 0.42 s" and not comm_ok and lost
    reason, _, _ = mon.evaluate(_motors(right=_wheel(1, hb=math.inf)))
    assert reason == "heartbeat lost: right (node 1) never heard"
    reason, comm_ok, _ = mon.evaluate(_motors(right=_wheel(1, state="IDLE", errors=("WATCHDOG_TIMER_EXPIRED",))))
    assert reason == "right axis error: WATCHDOG_TIMER_EXPIRED" and comm_ok
    reason, _, _ = mon.evaluate(_motors(left=_wheel(0, state="IDLE")))
    assert reason == "left axis not armed: IDLE"
    # while a transition runs, not armed is expected; so is ESTOP_REQUESTED after our own e-stop
    assert mon.evaluate(_motors(left=_wheel(0, state="IDLE")), transitioning=True)[0] == ""
    estopped = _motors("inactive", _wheel(0, state="IDLE", errors=("ESTOP_REQUESTED",)), _wheel(1, state="IDLE", errors=("ESTOP_REQUESTED",)))
    assert mon.evaluate(estopped, expected_errors={"ESTOP_REQUESTED"})[0] == ""
    assert "ESTOP_REQUESTED" in mon.evaluate(estopped)[0]
    # an inactive driver's idle axes are fine
    assert mon.evaluate(_motors("inactive", _wheel(0, state="IDLE"), _wheel(1, state="IDLE")))[0] == ""
    sending = mon.evaluate(_motors(fault="send failing: Transmit buffer full; other"))[0]
    assert sending == "send failing: Transmit buffer full"


def test_shape_command_hold_cap_rate_limit_and_nan() -> None:
    none = Limits()
    assert shape_command([0.4, 0.4], [0.4, 0.4], none, 0.15) == pytest.approx([0.4, 0.4])
    assert shape_command([0.5, 0.5], [0.0, 0.0], none, 0.15) == pytest.approx([0.15, 0.15])  # ramps up
    hold = Limits()
    hold.stop("x")
    assert shape_command([0.5, 0.5], [0.4, 0.3], hold, 0.15) == pytest.approx([0.0, 0.0])  # zero at once
    assert shape_command([0.5, 0.5], [0.1, 0.0], hold, 0.15) == pytest.approx([0.0, 0.0])
    slow = Limits()
    slow.slow(0.2, "y")
    assert shape_command([0.4, 0.2], [0.4, 0.2], slow, 1.0) == pytest.approx([0.2, 0.1])  # curvature kept
    assert shape_command([0.5, 0.5], [0.5, 0.5], slow, 0.15) == pytest.approx([0.2, 0.2])  # capped at once
    assert shape_command([math.nan, 0.3], [0.1, 0.1], none, 0.15) == pytest.approx([0.0, 0.0])
    assert shape_command([0.3, 0.3], [math.nan, 0.0], none, 0.15) == pytest.approx([0.15, 0.15])
    assert cap_wheels([-0.4, 0.2], 0.1) == pytest.approx([-0.1, 0.05])
    assert cap_wheels(np.array([0.0, 0.0]), 0.0) == pytest.approx([0.0, 0.0])
