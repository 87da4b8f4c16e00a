"""The ODrive CAN driver (hal.motors) against the ODrive twin (firmware_sim.odrive) running in a
separate process, over a real kernel vcan interface: configure, activate, drive with SI feedback,
deactivate; the twin's axis watchdog expiring when commands stop, and the explicit re-arm."""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
import time
from collections.abc import Awaitable, Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from firmware_sim.odrive import twin_config_for
from hal.motors import MotorsConfig, create_motor_driver
from hal.motors.odrive_can import OdriveCanMotors

pytestmark = pytest.mark.vcan

REPO = Path(__file__).resolve().parents[2]
WATCHDOG = 2.0  # [s] the twin's axis watchdog
# Generous bounds: inside a VM without KVM, Python runs ~30x slower; no test measures speed.
STARTUP = 120.0  # [s] for the twin process to import and reach the bus
SCENARIO = 120.0  # [s] for one driver scenario


@dataclass
class TwinProcess:
    process: subprocess.Popen[str]

    def snapshot(self) -> dict[str, Any]:
        """The twin's snapshot (OdriveTwin.snapshot), asked for over the process's stdin."""
        assert self.process.stdin is not None and self.process.stdout is not None
        self.process.stdin.write("snapshot\n")
        self.process.stdin.flush()
        return json.loads(self.process.stdout.readline())

    def finish(self) -> int:
        """Close its stdin and return its exit status."""
        assert self.process.stdin is not None
        self.process.stdin.close()
        return self.process.wait(timeout=STARTUP)


def motors_config(channel: str) -> MotorsConfig:
    return MotorsConfig(
        interface="socketcan",
        channel=channel,
        startup_timeout=30.0,
        state_timeout=10.0,
        heartbeat_timeout=2.0,
        encoder_staleness=2.0,
    )


@pytest.fixture(scope="module")
def twin(vcan_channel: str) -> Iterator[TwinProcess]:
    """One twin process for the module (each test configures a driver of its own)."""
    twin_config = twin_config_for(motors_config(vcan_channel), watchdog_timeout=WATCHDOG, tick_period=0.01)
    process = subprocess.Popen(
        [sys.executable, "-m", "tests.vcan.odrive_twin_process", vcan_channel, twin_config.model_dump_json()],
        cwd=REPO,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert process.stdout is not None
        assert process.stdout.readline().strip() == "ready", "the twin process did not start"
        twin = TwinProcess(process)
        yield twin
        assert twin.finish() == 0, "the twin process did not end cleanly"
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()


def scenario(body: Callable[[], Awaitable[None]]) -> None:
    asyncio.run(asyncio.wait_for(body(), timeout=SCENARIO))


async def eventually(done: Callable[[], bool], what: str, timeout: float = 30.0) -> None:
    """Wait until done() holds (a condition, not a speed requirement)."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout
    while not done():
        if loop.time() > deadline:
            raise AssertionError(f"not reached within {timeout} s: {what}")
        await asyncio.sleep(0.02)


async def drive(driver: OdriveCanMotors, left: float, right: float, seconds: float, period: float = 0.05) -> None:
    """The daemon's control loop, reduced: a command every period [s] (feeds the watchdog)."""
    for _ in range(round(seconds / period)):
        driver.command(left, right)
        await asyncio.sleep(period)


def new_driver(channel: str) -> OdriveCanMotors:
    driver = create_motor_driver(motors_config(channel))
    assert isinstance(driver, OdriveCanMotors)
    return driver


def test_the_driver_configures_and_drives_the_twin_in_another_process(twin: TwinProcess, vcan_channel: str) -> None:
    async def body() -> None:
        driver = new_driver(vcan_channel)
        await driver.configure()
        try:
            assert driver.lifecycle == "inactive"
            await driver.activate()
            state = driver.state()
            assert state.left.axis_state == "CLOSED_LOOP_CONTROL" and state.right.axis_state == "CLOSED_LOOP_CONTROL"
            await drive(driver, 0.25, -0.15, 1.0)
            commanding = asyncio.create_task(drive(driver, 0.25, -0.15, SCENARIO))
            try:
                await eventually(
                    lambda: driver.state().left.velocity == pytest.approx(0.25, abs=0.02)
                    and driver.state().right.velocity == pytest.approx(-0.15, abs=0.02),
                    "rim speeds [m/s] reported back as commanded",
                )
            finally:
                commanding.cancel()
            state = driver.state()
            assert state.left.position is not None and state.left.position > 0.0
            assert state.right.position is not None and state.right.position < 0.0
            assert state.health["fault"] is None, state.health
            assert state.health["counters"].get("malformed", 0) == 0
            assert state.health["counters"]["heartbeats"] > 0 and state.health["counters"]["encoder_frames"] > 0
            await driver.deactivate()
            state = driver.state()
            assert state.left.axis_state == "IDLE" and state.right.axis_state == "IDLE"
        finally:
            await driver.shutdown()

    scenario(body)
    snapshot = twin.snapshot()  # what the other process saw
    for node in ("0", "1"):
        axis = snapshot["axes"][node]
        assert axis["state"] == "IDLE" and axis["axis_error"] == 0
        assert axis["control_mode"] == 2  # VELOCITY_CONTROL, set by configure()
        assert axis["input_vel"] == 0.0  # deactivate() commanded zero
    counters = snapshot["counters"]
    assert counters.get("tick_errors", 0) == 0 and counters.get("malformed", 0) == 0
    assert counters["frames_sent"] > 0 and counters["frames_applied"] > 0  # both ways across processes


def test_the_twin_watchdog_disarms_when_commands_stop_and_only_a_rearm_restores(
    twin: TwinProcess, vcan_channel: str
) -> None:
    async def body() -> None:
        driver = new_driver(vcan_channel)
        await driver.configure()
        await driver.activate()
        try:
            await drive(driver, 0.2, 0.2, 0.5)
            await eventually(
                lambda: "WATCHDOG_TIMER_EXPIRED" in driver.state().left.axis_errors
                and "WATCHDOG_TIMER_EXPIRED" in driver.state().right.axis_errors,
                "the watchdog expiring on both axes after commands stop",
            )
            state = driver.state()
            assert state.left.axis_state == "IDLE" and state.right.axis_state == "IDLE"
            assert state.health["state"] == "fault" and "WATCHDOG_TIMER_EXPIRED" in state.health["fault"]
            assert driver.lifecycle == "active"  # the device disarmed, not the driver
            await driver.clear_and_activate()
            commanding = asyncio.create_task(drive(driver, 0.2, 0.2, SCENARIO))
            try:
                await eventually(
                    lambda: driver.state().left.velocity == pytest.approx(0.2, abs=0.02)
                    and driver.state().health["fault"] is None,
                    "driving again, with no fault, after clear-and-activate",
                )
            finally:
                commanding.cancel()
            state = driver.state()
            assert state.left.axis_errors == () and state.left.axis_state == "CLOSED_LOOP_CONTROL"
        finally:
            await driver.shutdown()

    scenario(body)


def test_frames_queued_while_the_loop_was_blocked_are_all_read_at_the_next_wakeup(
    twin: TwinProcess, vcan_channel: str
) -> None:
    """A control loop that ran late must not fall behind the bus: every frame the kernel queued
    meanwhile is handled in the next loop iteration (python-can's Notifier reads one per wake-up,
    so the daemon, which yields once between late cycles, used to see live nodes as silent)."""

    async def body() -> None:
        driver = new_driver(vcan_channel)
        await driver.configure()
        try:
            await asyncio.sleep(0.2)
            before = driver.state().health["counters"]
            time.sleep(2.0)  # the loop blocked: the twin's heartbeats and encoder frames queue in the kernel
            for _ in range(2):  # this task resumes in the first iteration, before that iteration's readers run
                await asyncio.sleep(0)
            after = driver.state().health["counters"]
            handled = (after["heartbeats"] + after["encoder_frames"]) - (before["heartbeats"] + before["encoder_frames"])
            assert handled >= 20, f"only {handled} frames handled in one loop iteration after a 2 s block"
            assert after["heartbeats"] - before["heartbeats"] >= 4, (before, after)  # both nodes, ~10 Hz each
        finally:
            await driver.shutdown()

    scenario(body)
