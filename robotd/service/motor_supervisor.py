"""The motor driver's lifecycle while the daemon runs: arm, disarm, stop on faults, recover.

The control loop calls `update()` once per cycle with the driver's state and what it wants (the
motors armed or not); lifecycle transitions (`activate`, `clear_and_activate`, `deactivate`, a
re-configure in place) run as asyncio tasks, one at a time, so the loop never waits
for the devices. `send()` writes the cycle's wheel command when the driver is active and no
transition runs; it is also what feeds the ODrive watchdog.

Faults (`MotorFaultMonitor`): heartbeat loss, axis errors, an axis that should be armed and is
not, failing sends, a failed arming. A fault always stops the robot (the loop holds while
`fault` is set) and is reported once (event ``fault``; ``fault_cleared`` when it is gone).
Recovery (`MotorFaultPolicy`): with ``recover``, once both nodes have been heard again for
``recovery_delay`` seconds, the driver re-arms through the explicit sequence — after a heartbeat
loss a full re-configure in place (the node may have rebooted and lost its control mode and
limits: deactivate, cleanup, configure the same driver), then `clear_and_activate` (Clear_Errors,
closed-loop control confirmed by heartbeats). Failed attempts are retried every
``retry_interval`` and, with ``max_attempts``, latch. With ``latch`` the fault latches at once.
A latched fault holds the robot until `resume()` (cmd/resume).

E-stop (`estop()`): cancels any transition, sends Estop to both axes (they disarm with
ESTOP_REQUESTED, which is then expected and not a fault) and latches until `resume()`; the
next arming goes through `clear_and_activate`. An ``ESTOP_REQUESTED`` the supervisor did not
cause (an Estop frame from another bus node, the axis' own) is never treated as a fault to
recover from: it latches the same e-stop (`estopped`, `axis_estop` says why, reported once as
event ``estop``) and nothing clears it on the axes until `resume()` and the next arming.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import re
from collections import Counter
from collections.abc import Callable, Coroutine
from typing import Any

from hal.component import Lifecycle
from hal.motors.base import MotorDriver, MotorError, MotorsState

from .config import MotorFaultPolicy
from .safety import MotorFaultMonitor

log = logging.getLogger("robotd.motors")

_ESTOP = "ESTOP_REQUESTED"

Report = Callable[[str, str, str, dict[str, Any]], None]
"""report(kind, message, severity, data): an event for the telemetry and the log."""


class MotorSupervisor:
    """factory() builds an unconfigured driver (called again only if a re-configure finds the
    driver shut down)."""

    def __init__(
        self,
        factory: Callable[[], MotorDriver],
        policy: MotorFaultPolicy,
        heartbeat_timeout: float,
        report: Report,
        *,
        disarm_when_idle: bool = True,
        idle_disarm_delay: float = 1.0,
    ) -> None:
        self._factory = factory
        self.policy = policy
        self.monitor = MotorFaultMonitor(heartbeat_timeout)
        self._report = report
        self.disarm_when_idle = disarm_when_idle
        self.idle_disarm_delay = idle_disarm_delay
        self.driver: MotorDriver = factory()
        self.generation = 0  # bumps at every re-configure: wheel positions restart
        self.fault = ""
        self.latched = False
        self.estopped = False
        self.axis_estop = ""
        self.attempts = 0
        self.counters: Counter[str] = Counter()
        self._arm_error = ""
        self._needs_reconfigure = False
        self._comm_ok_since: float | None = None
        self._next_attempt = 0.0
        self._idle_since: float | None = None
        self._expected_errors: set[str] = set()
        self._task: asyncio.Task[None] | None = None
        self._task_name = ""

    # ------------------------------------------------------------------ queries
    @property
    def busy(self) -> bool:
        """A lifecycle transition is running."""
        return self._task is not None and not self._task.done()

    @property
    def transition(self) -> str:
        return self._task_name if self.busy else ""

    @property
    def ready(self) -> bool:
        """Armed, nothing in progress, no fault, no e-stop: commands move the robot."""
        return self.driver.lifecycle == "active" and not self.busy and not self.fault and not self.estopped and not self.latched

    def state(self) -> MotorsState:
        return self.driver.state()

    # ------------------------------------------------------------------ start / stop
    async def configure(self) -> None:
        """Configure the driver (start-up); MotorError if the devices do not answer."""
        await self.driver.configure()

    async def shutdown(self, timeout: float) -> None:
        """Cancel any transition, disarm (zero, IDLE, confirmed within timeout), close the driver."""
        await self._cancel_task()
        if self.driver.lifecycle == "active":
            try:
                await asyncio.wait_for(self.driver.deactivate(), timeout)
            except (MotorError, TimeoutError) as exc:
                log.warning("motors: disarming at shutdown not confirmed: %s", exc)
        await self.driver.shutdown()

    # ------------------------------------------------------------------ every cycle
    def update(self, now: float, state: MotorsState, *, want_armed: bool, wheels_still: bool) -> None:
        """Track faults and start the transition the situation needs (at most one at a time)."""
        self._check_axis_estop(state)
        reason, comm_ok, lost = self.monitor.evaluate(state, transitioning=self.busy, expected_errors=self._expected_errors)
        if self._arm_error:
            reason = f"{reason}; {self._arm_error}" if reason else self._arm_error
        self._track(now, reason, comm_ok, lost)
        if self.busy or self.estopped:
            return
        active = state.lifecycle == "active"
        if want_armed and not self.latched:
            self._idle_since = None
            if self.fault:
                if self._may_attempt(now, comm_ok, state):
                    self._spawn(self._recover(), "recover")
            elif not active:
                self._spawn(self._arm(), "arm")
            return
        if active and self.disarm_when_idle and not want_armed:
            if not wheels_still:
                self._idle_since = None
                return
            self._idle_since = now if self._idle_since is None else self._idle_since
            if now - self._idle_since >= self.idle_disarm_delay:
                self._idle_since = None
                self._spawn(self._disarm(), "disarm")

    def send(self, left: float, right: float) -> bool:
        """Write the wheel rim speeds [m/s] when the driver is active and idle; True if sent."""
        if self.driver.lifecycle != "active" or self.busy:
            return False
        self.driver.command(left, right)
        return True

    # ------------------------------------------------------------------ operator
    def estop(self) -> None:
        """Emergency stop now: Estop to both axes, any transition cancelled, latched until resume()."""
        if self._task is not None:
            self._task.cancel()
        self.estopped = True
        self._expected_errors = {_ESTOP}
        self.counters["estops"] += 1
        try:
            self.driver.estop()
        except MotorError as exc:  # e.g. the driver is being replaced: nothing is armed then
            self.counters["estop_not_sent"] += 1
            log.warning("motors: e-stop not sent (%s); the axes are not armed", exc)

    def resume(self) -> None:
        """Release a latched e-stop or fault; re-arming happens when motion is wanted."""
        self.estopped = False
        self.axis_estop = ""
        self.latched = False
        self.attempts = 0
        self._next_attempt = 0.0

    def _check_axis_estop(self, state: MotorsState) -> None:
        """An ESTOP_REQUESTED nobody here asked for latches the e-stop (never a recoverable fault)."""
        if _ESTOP in self._expected_errors:
            return
        nodes = [f"{name} (node {w.node_id})" for name, w in (("left", state.left), ("right", state.right))
                 if _ESTOP in w.axis_errors]
        if not nodes:
            return
        self.axis_estop = f"the axes report ESTOP_REQUESTED: {', '.join(nodes)}"
        self.counters["axis_estops"] += 1
        self.estop()
        self._report("estop", f"motors: {self.axis_estop}; e-stop latched until cmd/resume", "error",
                     {"component": "motors", "source": "bus", "reason": self.axis_estop})

    # ------------------------------------------------------------------ internals
    def _track(self, now: float, reason: str, comm_ok: bool, lost: bool) -> None:
        if lost:
            self._needs_reconfigure = True
        if comm_ok:
            self._comm_ok_since = now if self._comm_ok_since is None else self._comm_ok_since
        else:
            self._comm_ok_since = None
        if reason and not self.fault:
            self.fault = reason
            self.attempts = 0
            self._next_attempt = now + self.policy.recovery_delay
            self.counters["faults"] += 1
            if self.policy.action == "latch":
                self.latched = True
            then = "latched until cmd/resume" if self.latched else "re-arming when it clears"
            self._report("fault", f"motors: {reason}; robot stopped, {then}", "error", {"component": "motors", "reason": reason})
        elif reason and reason != self.fault:
            if _gist(reason) != _gist(self.fault):  # not just a longer silence
                log.info("motors: fault now: %s", reason)
            self.fault = reason
        elif not reason and self.fault and not self.busy:
            self._report("fault_cleared", f"motors: fault cleared ({self.fault})", "info", {"component": "motors"})
            self.fault = ""

    def _may_attempt(self, now: float, comm_ok: bool, state: MotorsState) -> bool:
        if now < self._next_attempt:
            return False
        if state.lifecycle == "unconfigured":  # a failed re-configure: only configure can tell
            return True
        return comm_ok and self._comm_ok_since is not None and now - self._comm_ok_since >= self.policy.recovery_delay

    def _spawn(self, coro: Coroutine[Any, Any, None], name: str) -> None:
        self._task_name = name
        self._task = asyncio.get_running_loop().create_task(coro, name=f"motors-{name}")

    async def _cancel_task(self) -> None:
        task, self._task = self._task, None
        if task is not None and not task.done():
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task

    async def _arm(self) -> None:
        try:
            # a node lost while nothing was wanted may have rebooted (power-up control mode and
            # limits) and its fault may have cleared before this goal: re-configure first
            if self._needs_reconfigure or self.driver.lifecycle == "unconfigured":
                await self._reconfigure()
            if self._expected_errors or self.generation:
                await self.driver.clear_and_activate()
            else:
                await self.driver.activate()
        except MotorError as exc:
            self._failed("arming", exc)
            return
        self._needs_reconfigure = False
        self._armed("motors armed")

    async def _recover(self) -> None:
        self.counters["recovery_attempts"] += 1
        try:
            if self._needs_reconfigure or self.driver.lifecycle in ("unconfigured", "finalized"):
                await self._reconfigure()
            await self.driver.clear_and_activate()
        except MotorError as exc:
            self._failed("re-arming", exc)
            return
        self._needs_reconfigure = False
        self.counters["recoveries"] += 1
        self._armed(f"motors re-armed after: {self.fault or 'fault'}")

    async def _reconfigure(self) -> None:
        """The same driver re-configured in place (deactivate -> cleanup -> configure, the HAL
        component lifecycle); only a driver already shut down is replaced by a fresh one."""
        d = self.driver
        if d.lifecycle == Lifecycle.ACTIVE:
            with contextlib.suppress(MotorError):
                await d.deactivate()  # inactive afterwards even when the IDLE is not confirmed
        if d.lifecycle == Lifecycle.INACTIVE:
            with contextlib.suppress(MotorError):
                await d.cleanup()
        if d.lifecycle == Lifecycle.FINALIZED:
            self.driver = self._factory()
        self.generation += 1
        self.counters["reconfigures"] += 1
        await self.driver.configure()

    async def _disarm(self) -> None:
        try:
            await self.driver.deactivate()
        except MotorError as exc:
            log.warning("motors: disarming not confirmed: %s", exc)
            return
        log.info("motors disarmed (idle): axes IDLE")

    def _armed(self, text: str) -> None:
        self._arm_error = ""
        self._expected_errors = set()
        self.attempts = 0
        log.info("%s", text)

    def _failed(self, what: str, exc: MotorError) -> None:
        loop_now = asyncio.get_running_loop().time()
        self.attempts += 1
        self.counters["failed_attempts"] += 1
        self._arm_error = f"{what} failed: {exc}"
        self._next_attempt = loop_now + self.policy.retry_interval
        limit = self.policy.max_attempts
        if limit and self.attempts >= limit and not self.latched:
            self.latched = True
            self._report(
                "fault",
                f"motors: {what} failed {self.attempts} times; latched until cmd/resume: {exc}",
                "error",
                {"component": "motors", "attempts": self.attempts},
            )
        else:
            log.warning("motors: %s failed (attempt %d): %s", what, self.attempts, exc)


def _gist(reason: str) -> str:
    """The reason without its durations ("silent for 0.42 s")."""
    return re.sub(r"\d+(\.\d+)? s\b", "", reason)
