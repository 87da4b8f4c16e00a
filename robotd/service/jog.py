"""``cmd/jog``: drive a fixed body twist by hand (commissioning: wheel directions, gearing).

A jog command ``{"v": m/s, "omega": rad/s, "hold": s}`` asks for that twist during ``hold``
seconds (at most ``MAX_HOLD_S`` = 0.5 s, the dead-man timeout): the operator's client repeats it
(``robotctl jog`` at 10 Hz) and the robot brakes to a stop when the repetitions stop (client
killed, link lost, key released). It is refused while a goal is driven, while an e-stop or a
motor-fault latch holds, and clamped to ``JogLimits``.

While a jog holds, the daemon's cycle replaces the planner's (idle) wheel command with the jog's,
filtered by the controller's own safety filter (the OSQP QP over the perceived obstacles, eq 14-15)
and then by the same ``shape_command`` limits (stale sensors, e-stop, acceleration) as any
command. Units SI; twist in base_link (REP-103: +x forward, +omega counter-clockwise).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from robotd.planning.kinematics import twist_to_wheels
from robotd.planning.obstacles import ObstacleSet, near
from robotd.planning.types import Command

from .commands import Decision

#: the dead-man timeout: a jog never holds longer than this after its last command [s]
MAX_HOLD_S = 0.5


@dataclass(frozen=True)
class JogLimits:
    """Largest jog twist: forward speed [m/s] and yaw rate [rad/s] (a fraction of the robot's limits)."""

    v_max: float = 0.25
    omega_max: float = 0.8


@dataclass(frozen=True)
class JogRequest:
    """A clamped jog: twist (v [m/s], omega [rad/s]) until ``until`` (the daemon's monotonic clock) [s]."""

    v: float
    omega: float
    until: float


class Jog:
    """The daemon's jog state: accepts ``cmd/jog`` and, while one holds, produces the filtered command."""

    def __init__(self, limits: JogLimits | None = None) -> None:
        self.limits = limits or JogLimits()
        self.request: JogRequest | None = None
        self.count = 0

    def accept(self, v: float, omega: float, hold: float, now: float, *, busy: str = "") -> Decision:
        """A validated jog at time ``now`` [s]; ``busy``: why the daemon cannot jog now (goal, e-stop)."""
        if busy:
            self.request = None
            return Decision.reject(busy)
        if not all(math.isfinite(x) for x in (v, omega, hold)) or hold <= 0:
            return Decision.reject("jog needs finite v, omega and hold > 0")
        lim = self.limits
        v_c = max(-lim.v_max, min(lim.v_max, v))
        w_c = max(-lim.omega_max, min(lim.omega_max, omega))
        hold_c = min(hold, MAX_HOLD_S)
        self.request = JogRequest(v_c, w_c, now + hold_c)
        self.count += 1
        clamped = " (clamped)" if (v_c, w_c) != (v, omega) else ""
        return Decision.accept(f"jog v {v_c:.2f} m/s omega {w_c:.2f} rad/s for {hold_c:.2f} s{clamped}")

    def decide(self, daemon: Any, jog: tuple[float, float, float], now: float) -> Decision:
        """``cmd/jog`` as the daemon's ``decide`` sees it: refused while a goal, an e-stop or a latch holds."""
        busy = ""
        if daemon.motors.estopped or daemon.safety_state.latched:
            busy = "e-stop latched: send cmd/resume first"
        elif daemon.motors.latched:
            busy = "motor fault latched: send cmd/resume first"
        elif daemon.goal is not None and not daemon.goal_reached and not daemon.unreachable_reason:
            busy = "driving to a goal: send cmd/stop first"
        return self.accept(*jog, now, busy=busy)

    def active(self, now: float) -> bool:
        return self.request is not None and now < self.request.until

    def cancel(self) -> None:
        self.request = None

    def apply(self, now: float, pose: np.ndarray, obstacles: ObstacleSet, cmd: Command, controller: Any) -> Command:
        """``cmd`` unchanged unless a jog holds; then the jog's wheel speeds through the controller's safety filter."""
        if not self.active(now):
            self.request = None
            return cmd
        assert self.request is not None
        p = controller.params
        u_ref = twist_to_wheels(self.request.v, self.request.omega, p.robot.half_track)
        reach = p.robot.circumscribed_radius + p.robot.v_max * 1.0 + 1.0
        local = near(obstacles, pose, reach).inflated(p.robot.inflation)
        if not p.safety.enabled:  # the planner's commands go unfiltered then too
            return replace(cmd, wheel_speeds=np.asarray(u_ref, dtype=float), v=self.request.v, omega=self.request.omega)
        res = controller.safety.filter(pose, u_ref, controller.u_prev, local)
        controller.u_prev = np.asarray(res.u, dtype=float)
        diag = cmd.diagnostics
        diag.qp_status, diag.xi, diag.min_pseudo_distance = res.status, res.xi, res.h
        diag.reason = f"jog ({res.reason})" if res.reason else "jog"
        v = 0.5 * float(res.u[0] + res.u[1])
        omega = float(res.u[1] - res.u[0]) / (2.0 * p.robot.half_track)
        return replace(cmd, wheel_speeds=np.asarray(res.u, dtype=float), v=v, omega=omega, diagnostics=diag)
