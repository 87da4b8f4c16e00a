"""The ODrive CAN driver against the ODrive twin on a private python-can virtual bus: lifecycle,
driving with SI feedback, watchdog expiry and recovery, e-stop, heartbeat loss, bad frames."""

from __future__ import annotations

import asyncio
import math
import time
import uuid
from collections.abc import Awaitable, Callable, Iterator
from dataclasses import dataclass

import can
import pytest

from firmware_sim.odrive import FirstOrderPlant, OdriveTwin, OdriveTwinConfig
from hal.motors import MotorsConfig, MotorStateError, MotorTimeoutError, create_motor_driver
from hal.motors.odrive_can import OdriveCanMotors
from hal.motors.odrive_protocol import AxisState, ControlMode, InputMode, SetAxisState

WATCHDOG = 0.3


@dataclass
class Rig:
    twin: OdriveTwin
    plant: FirstOrderPlant
    config: MotorsConfig
    channel: str

    def driver(self, **overrides: object) -> OdriveCanMotors:
        config = self.config.model_copy(update=overrides) if overrides else self.config
        driver = create_motor_driver(config)
        assert isinstance(driver, OdriveCanMotors)
        return driver


@pytest.fixture
def rig() -> Iterator[Rig]:
    channel = f"motors-test-{uuid.uuid4()}"
    twin_bus = can.Bus(interface="virtual", channel=channel)
    plant = FirstOrderPlant(time_constant=0.02)
    twin = OdriveTwin(twin_bus, plant, OdriveTwinConfig(watchdog_timeout=WATCHDOG, tick_period=0.01))
    # generous timeouts: the machine running the tests may be loaded; no test measures speed
    config = MotorsConfig(
        interface="virtual",
        channel=channel,
        startup_timeout=2.0,
        state_timeout=1.0,
        heartbeat_timeout=0.5,
        encoder_staleness=0.3,
    )
    twin.start()
    try:
        yield Rig(twin, plant, config, channel)
    finally:
        twin.stop()
        twin_bus.shutdown()


def scenario(body: Callable[[], Awaitable[None]]) -> None:
    asyncio.run(asyncio.wait_for(body(), timeout=20.0))


async def eventually(done: Callable[[], bool], what: str, timeout: float = 2.0) -> None:
    """Wait until done() holds (a condition, not a speed requirement: the timeout is generous)."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout
    while not done():
        if loop.time() > deadline:
            raise AssertionError(f"not reached within {timeout} s: {what}")
        await asyncio.sleep(0.01)


async def drive(driver: OdriveCanMotors, left: float, right: float, seconds: float, period: float = 0.05) -> None:
    """The daemon's control loop, reduced: command every period."""
    for _ in range(round(seconds / period)):
        driver.command(left, right)
        await asyncio.sleep(period)


def test_configure_sets_velocity_mode_and_limits_without_motion(rig: Rig) -> None:
    async def body() -> None:
        driver = rig.driver(input_mode="vel_ramp")
        await driver.configure()
        try:
            assert driver.lifecycle == "inactive"
            expected_limit = rig.config.transmission.rim_limit_to_motor(rig.config.velocity_limit)
            await eventually(
                lambda: all(a.control_mode == ControlMode.VELOCITY_CONTROL for a in rig.twin.axes.values()),
                "velocity control mode on both axes",
            )
            for axis in rig.twin.axes.values():
                assert axis.input_mode == InputMode.VEL_RAMP
                assert axis.vel_limit == pytest.approx(expected_limit, rel=1e-6)
                assert axis.current_limit == pytest.approx(rig.config.current_limit)
                assert axis.state == AxisState.IDLE
            state = driver.state()
            assert state.left.axis_state == "IDLE" and state.right.axis_state == "IDLE"
            assert state.health["fault"] is None
            with pytest.raises(MotorStateError, match="command"):
                driver.command(0.1, 0.1)
        finally:
            await driver.shutdown()

    scenario(body)


def test_drive_speeds_arrive_and_feedback_comes_back_in_si(rig: Rig) -> None:
    async def body() -> None:
        driver = rig.driver()
        await driver.configure()
        await driver.activate()
        try:
            assert driver.lifecycle == "active"
            assert all(a.state == AxisState.CLOSED_LOOP_CONTROL for a in rig.twin.axes.values())
            await drive(driver, 0.3, -0.2, 0.5)
            motor = rig.config.transmission.rim_speed_to_motor([0.3, -0.2])
            # the right motor is mirrored (direction -1): a backward rim speed is a positive motor speed
            assert rig.twin.axes[0].input_vel == pytest.approx(motor[0], rel=1e-6)
            assert rig.twin.axes[1].input_vel == pytest.approx(motor[1], rel=1e-6) and motor[1] > 0
            state = driver.state()
            assert state.left.velocity == pytest.approx(0.3, abs=0.01)
            assert state.right.velocity == pytest.approx(-0.2, abs=0.01)
            assert state.left.position is not None and state.right.position is not None
            assert state.left.position > 0.3 and state.right.position < -0.2  # rad of the wheel, ~0.5 s driven
            assert math.isfinite(state.left.heartbeat_age) and math.isfinite(state.right.encoder_age)
            assert state.command == (0.3, -0.2)
            assert state.health["state"] == "ok" and state.health["counters"]["encoder_frames"] > 50
            assert state.health["counters"].get("malformed", 0) == 0
        finally:
            await driver.shutdown()
        await eventually(lambda: all(a.state == AxisState.IDLE for a in rig.twin.axes.values()), "idle on shutdown")

    scenario(body)


def test_commands_are_clamped_and_non_finite_means_stop(rig: Rig) -> None:
    async def body() -> None:
        driver = rig.driver()
        await driver.configure()
        await driver.activate()
        try:
            limit = rig.config.velocity_limit
            driver.command(5.0, -5.0)
            assert driver.state().command == (limit, -limit)
            await eventually(lambda: rig.twin.axes[0].input_vel > 0, "a clamped command")
            driver.command(math.nan, 0.2)
            driver.command(0.1, math.inf)
            assert driver.state().command == (0.0, 0.0)
            await eventually(lambda: rig.twin.axes[0].input_vel == 0.0, "stop after NaN")
            counters = driver.health.snapshot()["counters"]
            assert counters["command_clamped"] == 1 and counters["bad_command"] == 2
        finally:
            await driver.shutdown()

    scenario(body)


def test_watchdog_expiry_when_commands_stop_and_recovery(rig: Rig) -> None:
    async def body() -> None:
        driver = rig.driver()
        await driver.configure()
        await driver.activate()
        try:
            await drive(driver, 0.2, 0.2, 0.3)
            assert driver.state().health["fault"] is None
            await eventually(  # each axis reports it in its own heartbeat: wait for both
                lambda: all("WATCHDOG_TIMER_EXPIRED" in w.axis_errors for w in (driver.state().left, driver.state().right)),
                "watchdog expiry after commands stop",
            )
            state = driver.state()
            assert state.left.axis_state == "IDLE" and state.right.axis_state == "IDLE"
            assert state.health["state"] == "fault" and "WATCHDOG_TIMER_EXPIRED" in state.health["fault"]
            assert driver.lifecycle == "active"  # the driver did not disarm: the device did
            await driver.clear_and_activate()
            await drive(driver, 0.2, 0.2, 0.3)
            state = driver.state()
            assert state.left.axis_errors == () and state.left.axis_state == "CLOSED_LOOP_CONTROL"
            assert state.health["fault"] is None
            assert state.left.velocity == pytest.approx(0.2, abs=0.01)
        finally:
            await driver.shutdown()

    scenario(body)


def test_estop_then_clear_and_activate(rig: Rig) -> None:
    async def body() -> None:
        driver = rig.driver()
        await driver.configure()
        await driver.activate()
        try:
            await drive(driver, 0.3, 0.3, 0.2)
            driver.estop()
            assert driver.lifecycle == "inactive"
            with pytest.raises(MotorStateError):
                driver.command(0.3, 0.3)
            await eventually(
                lambda: all("ESTOP_REQUESTED" in w.axis_errors for w in (driver.state().left, driver.state().right)),
                "ESTOP_REQUESTED on both axes",
            )
            assert all(a.state == AxisState.IDLE for a in rig.twin.axes.values())
            await driver.clear_and_activate()
            assert driver.lifecycle == "active"
            assert all(a.state == AxisState.CLOSED_LOOP_CONTROL and a.axis_error == 0 for a in rig.twin.axes.values())
            await driver.deactivate()
            assert driver.lifecycle == "inactive"
            assert all(a.state == AxisState.IDLE for a in rig.twin.axes.values())
        finally:
            await driver.shutdown()

    scenario(body)


def test_silent_node_is_a_heartbeat_loss_fault(rig: Rig) -> None:
    async def body() -> None:
        driver = rig.driver()
        await driver.configure()
        await driver.activate()
        try:
            commanding = asyncio.create_task(drive(driver, 0.1, 0.1, 15.0))
            await asyncio.sleep(0.2)
            rig.twin.set_silent(rig.config.node_id_right)
            await eventually(lambda: driver.health.fault is not None, "a fault after the right node went silent")
            state = driver.state()
            assert "heartbeat lost: right (node 1)" in state.health["fault"]
            assert state.health["counters"]["heartbeat_lost"] == 1
            assert state.right.heartbeat_age > rig.config.heartbeat_timeout
            assert "left" not in state.health["fault"]
            rig.twin.set_silent(rig.config.node_id_right, False)
            await eventually(
                lambda: "heartbeat lost" not in (driver.state().health["fault"] or ""), "heartbeats back"
            )
            # while silent its watchdog expired: the device says so, and only a re-arm fixes it
            assert "right axis error: WATCHDOG_TIMER_EXPIRED" in driver.state().health["fault"]
            commanding.cancel()  # the control loop holds off while re-arming
            await driver.clear_and_activate()
            await drive(driver, 0.1, 0.1, 0.2)
            await eventually(lambda: driver.state().health["fault"] is None, "no fault after the re-arm")
        finally:
            commanding.cancel()
            await driver.shutdown()

    scenario(body)


def test_a_node_back_from_a_silence_starts_a_new_position_epoch(rig: Rig) -> None:
    """A node silent for longer than the heartbeat timeout may have rebooted (its position counts
    from zero again): the driver says so per wheel, and forgets the old position."""
    async def body() -> None:
        driver = rig.driver()
        await driver.configure()
        await driver.activate()
        try:
            await drive(driver, 0.3, 0.3, 0.5)
            before = driver.state()
            assert before.right.position is not None and before.right.position > 0.3
            assert (before.left.position_epoch, before.right.position_epoch) == (0, 0)
            rig.twin.set_silent(rig.config.node_id_right)
            await drive(driver, 0.0, 0.0, 2.0 * rig.config.heartbeat_timeout)
            rig.twin.reboot(rig.config.node_id_right)
            rig.twin.set_silent(rig.config.node_id_right, False)
            await eventually(lambda: driver.state().right.position_epoch == 1, "a new epoch for the right wheel")
            await eventually(lambda: driver.state().right.position is not None, "a position of the new epoch")
            after = driver.state()
            assert abs(after.right.position) < 0.05  # [rad] counted from the reboot, not 0.3+ rad
            assert after.left.position_epoch == 0 and after.left.position == pytest.approx(before.left.position, abs=0.05)
            assert after.health["counters"]["node_silences"] == 1
        finally:
            await driver.shutdown()

    scenario(body)


def test_frames_that_waited_while_the_driver_stalled_are_no_silence(rig: Rig) -> None:
    """A stalled host process (its loop blocked longer than the heartbeat timeout) finds the
    node's frames waiting, stamped when they arrived: the node was never silent, the epoch stays."""
    async def body() -> None:
        driver = rig.driver()
        await driver.configure()
        try:
            await eventually(lambda: driver.state().right.position is not None, "encoder estimates")
            frames_before = driver.state().health["counters"]["encoder_frames"]
            time.sleep(3.0 * rig.config.heartbeat_timeout)  # the loop is blocked: nothing is read
            await eventually(lambda: driver.state().health["counters"]["encoder_frames"] > frames_before + 20,
                             "the waiting frames read")
            state = driver.state()
            assert (state.left.position_epoch, state.right.position_epoch) == (0, 0)
            assert state.health["counters"].get("node_silences", 0) == 0
        finally:
            await driver.shutdown()

    scenario(body)


def test_motor_error_is_named_in_the_fault(rig: Rig) -> None:
    async def body() -> None:
        driver = rig.driver()
        await driver.configure()
        await driver.activate()
        try:
            rig.twin.inject_axis_error(rig.config.node_id_left)
            await eventually(lambda: driver.health.fault is not None, "fault after a motor error")
            assert driver.state().health["fault"] == "left axis error: MOTOR_FAILED"
        finally:
            await driver.shutdown()

    scenario(body)


def test_malformed_and_foreign_frames_are_counted_not_fatal(rig: Rig) -> None:
    async def body() -> None:
        driver = rig.driver()
        await driver.configure()
        intruder = can.Bus(interface="virtual", channel=rig.channel)
        try:
            raw = [
                (0x001, "00 00 00 00 01 00 00"),  # heartbeat node 0, 7 bytes
                (0x029, "00 00 c0 7f 00 00 00 00"),  # encoder node 1, NaN
                (0x009, "00 00 00 00 00 00 80 7f"),  # encoder node 0, inf
                (0x01E, "00"),  # unknown command for node 0
                (0x0A1, "00 00 00 00 01 00 00 00"),  # a heartbeat from node 5: not ours
            ]
            for can_id, payload in raw:
                intruder.send(can.Message(arbitration_id=can_id, data=bytes.fromhex(payload), is_extended_id=False))
            intruder.send(can.Message(arbitration_id=0x12345, data=bytes(8), is_extended_id=True))
            intruder.send(can.Message(arbitration_id=0x017, is_remote_frame=True, dlc=8, is_extended_id=False))
            await eventually(lambda: driver.health.counters["malformed"] >= 4, "malformed frames counted")
            await eventually(lambda: driver.health.counters["other_host_frames"] >= 1, "the other host's request")
            counters = driver.health.snapshot()["counters"]
            assert counters["malformed"] == 4
            assert counters["malformed.wrong_length"] == 1
            assert counters["malformed.non_finite"] == 2
            assert counters["malformed.unknown_command"] == 1
            assert counters["other_node_frames"] == 1
            assert counters["foreign_frames"] == 1
            assert counters["other_host_frames"] == 1
            assert counters.get("listener_errors", 0) == 0
            state = driver.state()
            assert state.left.axis_state == "IDLE" and state.health["fault"] is None
            await driver.activate()  # still fully working
        finally:
            intruder.shutdown()
            await driver.shutdown()

    scenario(body)


def test_configure_times_out_naming_the_missing_node(rig: Rig) -> None:
    async def body() -> None:
        rig.twin.set_silent(rig.config.node_id_right)
        driver = rig.driver(startup_timeout=0.5)
        with pytest.raises(MotorTimeoutError, match=r"no heartbeat from right \(node 1\)") as info:
            await driver.configure()
        assert "left" not in str(info.value)
        assert driver.lifecycle == "unconfigured"
        rig.twin.set_silent(rig.config.node_id_right, False)
        await driver.configure()  # a retry works once the node is back
        await driver.shutdown()

    scenario(body)


def test_configure_without_any_device(rig: Rig) -> None:
    async def body() -> None:
        driver = rig.driver(channel=f"empty-{uuid.uuid4()}", startup_timeout=0.2)
        with pytest.raises(MotorTimeoutError, match=r"left \(node 0\), right \(node 1\)"):
            await driver.configure()
        await driver.shutdown()
        await driver.shutdown()  # idempotent
        assert driver.lifecycle == "finalized"
        with pytest.raises(MotorStateError):
            await driver.configure()

    scenario(body)


def test_configure_idles_an_axis_left_armed(rig: Rig) -> None:
    async def body() -> None:
        axis = rig.twin.axes[rig.config.node_id_left]
        with rig.twin._lock:
            axis.handle(SetAxisState(AxisState.CLOSED_LOOP_CONTROL), rig.twin.now, 0.0, 0.0)
        driver = rig.driver()
        await driver.configure()
        try:
            await eventually(lambda: axis.state == AxisState.IDLE, "the armed axis idled")
            assert driver.health.counters["idled_at_configure"] == 1
        finally:
            await driver.shutdown()

    scenario(body)


def test_injected_bus_and_bus_voltage_request(rig: Rig) -> None:
    async def body() -> None:
        bus = can.Bus(interface="virtual", channel=rig.channel)
        driver = create_motor_driver(rig.config.model_copy(update={"channel": "ignored"}), bus=bus)
        assert isinstance(driver, OdriveCanMotors)
        await driver.configure()
        try:
            voltage, current = await driver.read_bus_voltage_current("right")
            assert voltage == pytest.approx(24.0) and current > 0.0
            assert driver.state().right.bus_voltage == pytest.approx(24.0)
        finally:
            await driver.shutdown()
        bus.send(can.Message(arbitration_id=0x7FF, data=b"", is_extended_id=False))  # still open: ours to close
        bus.shutdown()

    scenario(body)


def test_encoder_silence_makes_health_stale_not_faulted(rig: Rig) -> None:
    async def body() -> None:
        driver = rig.driver()
        await driver.configure()
        try:
            await eventually(lambda: driver.health.state() == "ok", "fresh encoder estimates")
            with rig.twin._lock:  # the device stops its cyclic encoder messages, heartbeats go on
                rig.twin.config = rig.twin.config.model_copy(update={"encoder_period": 0.0})
            await eventually(lambda: driver.health.state() == "stale", "stale encoder estimates")
            state = driver.state()
            assert state.health["fault"] is None
            assert state.left.encoder_age > rig.config.encoder_staleness
        finally:
            await driver.shutdown()

    scenario(body)


def test_cleanup_then_configure_in_place(rig: Rig) -> None:
    async def body() -> None:
        driver = rig.driver()
        await driver.configure()
        await driver.activate()
        await driver.deactivate()
        await driver.cleanup()
        assert driver.lifecycle == "unconfigured"
        await driver.configure()  # the same object, configured again (no rebuild, no generation)
        await driver.activate()
        assert driver.state().lifecycle == "active"
        await driver.shutdown()
        await driver.shutdown()
        assert driver.lifecycle == "finalized"

    scenario(body)


def test_async_with_and_a_warning_when_left_open(rig: Rig) -> None:
    import gc
    import warnings

    async def body() -> None:
        async with rig.driver() as driver:
            assert driver.lifecycle == "active"
        assert driver.lifecycle == "finalized"
        leaked = rig.driver()
        await leaked.configure()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            leaked.__del__()  # what the collector runs (python-can's notifier may hold the driver longer)
        assert any(issubclass(w.category, ResourceWarning) for w in caught)
        await leaked.shutdown()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            leaked.__del__()
            gc.collect()
        assert not any(issubclass(w.category, ResourceWarning) for w in caught)

    scenario(body)
