"""The daemon's safety policies, as pure decisions the control loop applies every cycle.

- `StaleSensors`: data older than the configured age per sensor kind (ultrasonic sensors, the
  camera, the wheel encoders) slows the robot to a wheel speed cap or stops it ([safety] policies);
  it reports each sensor going stale and recovering once.
- `MotorFaultMonitor`: heartbeat loss, axis errors, or an axis that should be armed and is not,
  read from the motor driver's wheel states; the loop stops the robot while a fault stands and
  re-arms it per `MotorFaultPolicy`.
- `shape_command`: the last word on the wheel speeds: a hold commands zero at once, a cap scales
  both wheels down together at once (the curvature is kept), and otherwise the change per cycle is
  limited to the wheel acceleration, so a cap going away never makes the wheels jump.

Units: seconds, m/s rim speeds [left, right].
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from hal.motors.base import MotorsState
from robotd.planning.obstacles import FloatArray

from .config import SafetyConfig, StalePolicy

_ARMED = "CLOSED_LOOP_CONTROL"


@dataclass
class Limits:
    """What the safety policies allow this cycle: hold (brake to zero) or cap [m/s] (None: no cap)."""

    hold_reasons: list[str] = field(default_factory=list)
    cap: float | None = None
    cap_reasons: list[str] = field(default_factory=list)

    @property
    def hold(self) -> bool:
        return bool(self.hold_reasons)

    def stop(self, reason: str) -> None:
        self.hold_reasons.append(reason)

    def slow(self, cap: float, reason: str) -> None:
        self.cap = cap if self.cap is None else min(self.cap, cap)
        self.cap_reasons.append(reason)

    @property
    def reason(self) -> str:
        """One line: why the robot holds, or why it is slowed; "" when neither."""
        if self.hold_reasons:
            return "; ".join(self.hold_reasons)
        if self.cap_reasons:
            return f"speed capped at {self.cap:g} m/s: " + "; ".join(self.cap_reasons)
        return ""


@dataclass(frozen=True)
class StaleChange:
    """A sensor went stale (stale=True) or recovered; age [s] (inf: never heard)."""

    component: str
    stale: bool
    age: float
    action: str


class StaleSensors:
    """Applies the [safety] stale policies. `stale` is the set of components stale right now."""

    def __init__(self, config: SafetyConfig, camera_enabled: bool = True) -> None:
        self.config = config
        self.camera_enabled = camera_enabled
        self.stale: set[str] = set()

    def evaluate(
        self,
        ultrasonic_ages: Mapping[str, float],
        camera_age: float | None,
        encoder_age: float,
        limits: Limits,
        degraded: Mapping[str, str] | None = None,
    ) -> list[StaleChange]:
        """Add this cycle's stale-data limits to `limits`; return the changes since the last call.

        Ages in seconds since the newest data (inf: never); camera_age None: camera not used.
        degraded: component -> reason for sensors whose data is doubted (hal.health degraded):
        the kind's stale policy applies to them as if they were stale (their events are the
        caller's: sensor_degraded / sensor_recovered).
        """
        checks: list[tuple[str, float, StalePolicy]] = [
            (f"ultrasonic.{name}", age, self.config.ultrasonic) for name, age in ultrasonic_ages.items()
        ]
        if self.camera_enabled and camera_age is not None:
            checks.append(("camera", camera_age, self.config.camera))
        checks.append(("encoders", encoder_age, self.config.encoders))
        now_stale: set[str] = set()
        changes: list[StaleChange] = []
        for name, age, policy in checks:
            age = age if isinstance(age, (int, float)) and not math.isnan(age) else math.inf
            if age > policy.max_age:
                now_stale.add(name)
                heard = "never heard" if math.isinf(age) else f"{age:.2f} s old"
                text = f"{name} stale ({heard})"
                if policy.action == "stop":
                    limits.stop(text)
                else:
                    limits.slow(policy.speed_cap, text)
                if name not in self.stale:
                    changes.append(StaleChange(name, True, age, policy.action))
            elif name in self.stale:
                changes.append(StaleChange(name, False, age, policy.action))
        for name, reason in (degraded or {}).items():
            policy = self.config.camera if name == "camera" else self.config.ultrasonic
            if name not in now_stale and (name != "camera" or self.camera_enabled):
                text = f"{name} degraded: {reason}"
                limits.stop(text) if policy.action == "stop" else limits.slow(policy.speed_cap, text)
        self.stale = now_stale
        return changes


class MotorFaultMonitor:
    """Reads a motor fault from the driver's state.

    heartbeat_timeout [s]: a node silent for longer is lost. `evaluate` returns (reason, comm_ok,
    heartbeat_lost): reason "" when nothing is wrong; comm_ok when both nodes are heard (so a
    re-arm can be tried); heartbeat_lost when a node is silent now.
    """

    def __init__(self, heartbeat_timeout: float) -> None:
        self.heartbeat_timeout = heartbeat_timeout

    def evaluate(
        self,
        state: MotorsState,
        *,
        transitioning: bool = False,
        expected_errors: Iterable[str] = (),
    ) -> tuple[str, bool, bool]:
        expected = set(expected_errors)
        reasons: list[str] = []
        lost = False
        for name in ("left", "right"):
            wheel = state.wheel(name)
            age = wheel.heartbeat_age
            if not age <= self.heartbeat_timeout:
                lost = True
                heard = "never heard" if math.isinf(age) else f"silent for {age:.2f} s"
                reasons.append(f"heartbeat lost: {name} (node {wheel.node_id}) {heard}")
                continue
            errors = [e for e in wheel.axis_errors if e not in expected]
            if errors:
                reasons.append(f"{name} axis error: {', '.join(errors)}")
            elif state.lifecycle == "active" and not transitioning and wheel.axis_state != _ARMED:
                reasons.append(f"{name} axis not armed: {wheel.axis_state}")
        fault = state.health.get("fault") or ""
        if "send failing" in fault:
            reasons.append(fault[fault.index("send failing") :].split(";")[0])
        return "; ".join(reasons), not lost, lost


def cap_wheels(u: ArrayLike, cap: float | None) -> FloatArray:
    """Scale (2,) wheel speeds so that neither exceeds cap [m/s] in magnitude (None: unchanged)."""
    w = np.asarray(u, dtype=float).reshape(2).copy()
    if cap is None:
        return w
    top = float(np.max(np.abs(w)))
    if top > cap:
        w *= cap / top if top > 0 else 0.0
    return w


def shape_command(
    u: ArrayLike, last: ArrayLike, limits: Limits, max_delta: float
) -> FloatArray:
    """The wheel speeds [m/s] to send: zero at once under a hold, otherwise within max_delta [m/s]
    of `last` (the previous command) per wheel, then capped at once. Non-finite input becomes zero.

    A hold or a cap is not rate-limited (as Nav2's collision monitor acts after the velocity
    smoother): it takes effect in the cycle that decides it, and the axes' own current and ramp
    limits bound the deceleration."""
    if limits.hold:
        return np.zeros(2)
    w = np.asarray(u, dtype=float).reshape(2)
    if not np.all(np.isfinite(w)):
        w = np.zeros(2)
    prev = np.asarray(last, dtype=float).reshape(2)
    if not np.all(np.isfinite(prev)):
        prev = np.zeros(2)
    return cap_wheels(np.clip(w, prev - max_delta, prev + max_delta), limits.cap)
