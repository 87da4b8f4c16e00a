"""The ODrive twin driven tick by tick against a raw host on a private python-can virtual bus:
cadence, state machine, watchdog, e-stop, ramp and limits, request answers, bad frames, faults."""

from __future__ import annotations

import asyncio
import uuid
from collections.abc import Iterator

import can
import numpy as np
import pytest

from firmware_sim.faults import LossyDelayLink
from firmware_sim.odrive import FirstOrderPlant, OdriveTwin, OdriveTwinConfig, twin_config_for
from hal.motors.config import MotorsConfig
from hal.motors.odrive_protocol import (
    AxisError,
    AxisState,
    BusVoltageCurrent,
    ClearErrors,
    Cmd,
    ControlMode,
    EncoderEstimates,
    Estop,
    GetRequest,
    Heartbeat,
    InputMode,
    Message,
    SetAxisState,
    SetControllerMode,
    SetInputVel,
    SetLimits,
    decode,
    encode,
)
from robotd.description import WheelTransmission

DT = 0.005  # half the encoder period: every cyclic due time is hit well inside a tick


class Host:
    """The other end of the bus: sends messages, collects decoded answers per (node, type)."""

    def __init__(self, bus: can.BusABC) -> None:
        self.bus = bus

    def send(self, node: int, message: Message) -> None:
        self.bus.send(encode(node, message))

    def send_raw(self, can_id: int, data: bytes) -> None:
        self.bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))

    def drain(self) -> list[tuple[int, Message]]:
        out = []
        while (frame := self.bus.recv(0.0)) is not None:
            decoded = decode(frame)
            out.append((decoded.node_id, decoded.message))
        return out


@pytest.fixture
def channel() -> str:
    return f"twin-test-{uuid.uuid4()}"


@pytest.fixture
def buses(channel: str) -> Iterator[tuple[can.BusABC, can.BusABC]]:
    twin_bus = can.Bus(interface="virtual", channel=channel)
    host_bus = can.Bus(interface="virtual", channel=channel)
    yield twin_bus, host_bus
    twin_bus.shutdown()
    host_bus.shutdown()


def make(buses: tuple[can.BusABC, can.BusABC], **cfg: object) -> tuple[OdriveTwin, Host, FirstOrderPlant]:
    plant = FirstOrderPlant(time_constant=0.0)
    twin = OdriveTwin(buses[0], plant, OdriveTwinConfig.model_validate(cfg))
    return twin, Host(buses[1]), plant


def run(twin: OdriveTwin, seconds: float, dt: float = DT) -> None:
    for _ in range(round(seconds / dt)):
        twin.tick(dt)


def of(messages: list[tuple[int, Message]], node: int, kind: type) -> list[Message]:
    return [m for n, m in messages if n == node and isinstance(m, kind)]


def arm(twin: OdriveTwin, host: Host, node: int, input_mode: int = InputMode.PASSTHROUGH) -> None:
    host.send(node, SetControllerMode(ControlMode.VELOCITY_CONTROL, input_mode))
    host.send(node, SetAxisState(AxisState.CLOSED_LOOP_CONTROL))
    twin.tick(DT)


def test_heartbeat_every_100ms_and_encoder_every_10ms(buses: tuple[can.BusABC, can.BusABC]) -> None:
    twin, host, _ = make(buses)
    run(twin, 0.945)  # 189 ticks: no due time falls on the last one
    out = host.drain()
    for node in (0, 1):
        beats = of(out, node, Heartbeat)
        assert len(beats) == 10  # due at 0.0, 0.1, ..., 0.9
        assert beats[0] == Heartbeat(0, AxisState.IDLE, 0, 0, 0)
        assert len(of(out, node, EncoderEstimates)) == 95  # due at 0.00 ... 0.94


def test_velocity_command_reaches_the_plant_and_comes_back(buses: tuple[can.BusABC, can.BusABC]) -> None:
    twin, host, plant = make(buses)
    arm(twin, host, 0)
    arm(twin, host, 1)
    host.send(0, SetInputVel(1.5, 0.0))
    host.send(1, SetInputVel(-0.5, 0.0))
    twin.tick(DT)
    host.drain()
    run(twin, 0.2)
    np.testing.assert_allclose(plant.velocities(), [1.5, -0.5])
    out = host.drain()
    for node, velocity in ((0, 1.5), (1, -0.5)):
        last = of(out, node, EncoderEstimates)[-1]
        assert isinstance(last, EncoderEstimates)
        assert last.velocity == pytest.approx(velocity)
        assert last.position == pytest.approx(velocity * 0.2, abs=abs(velocity) * 0.02)


def test_default_control_mode_is_position_so_velocity_input_does_not_move(
    buses: tuple[can.BusABC, can.BusABC],
) -> None:
    twin, host, plant = make(buses)
    host.send(0, SetAxisState(AxisState.CLOSED_LOOP_CONTROL))
    host.send(0, SetInputVel(1.0, 0.0))
    run(twin, 0.1)
    assert twin.axes[0].armed
    assert plant.velocities()[0] == 0.0


def test_watchdog_expires_when_frames_stop(buses: tuple[can.BusABC, can.BusABC]) -> None:
    twin, host, plant = make(buses, watchdog_timeout=0.2)
    arm(twin, host, 0)
    for _ in range(10):  # fed every 50 ms for 0.5 s: stays armed
        host.send(0, SetInputVel(1.0, 0.0))
        run(twin, 0.05)
    assert twin.axes[0].armed and plant.velocities()[0] == 1.0
    host.drain()
    run(twin, 0.3)  # silence longer than the timeout
    axis = twin.axes[0]
    assert axis.state == AxisState.IDLE and axis.axis_error == AxisError.WATCHDOG_TIMER_EXPIRED
    assert plant.velocities()[0] == 0.0
    beats = of(host.drain(), 0, Heartbeat)
    assert beats[-1] == Heartbeat(0x800, AxisState.IDLE, 0, 0, 0)
    assert axis.counters["watchdog_expired"] == 1


def test_watchdog_bit_of_firmware_0_6(buses: tuple[can.BusABC, can.BusABC]) -> None:
    twin, host, _ = make(buses, watchdog_timeout=0.05, watchdog_error_bit=0x01000000)
    arm(twin, host, 1)
    run(twin, 0.2)
    assert of(host.drain(), 1, Heartbeat)[-1].axis_error == 0x01000000  # type: ignore[union-attr]


def test_watchdog_is_not_armed_while_idle(buses: tuple[can.BusABC, can.BusABC]) -> None:
    twin, _, _ = make(buses, watchdog_timeout=0.05)
    run(twin, 0.3)
    assert twin.axes[0].axis_error == 0


def test_estop_clear_errors_and_rearm(buses: tuple[can.BusABC, can.BusABC]) -> None:
    twin, host, plant = make(buses)
    arm(twin, host, 0)
    host.send(0, SetInputVel(1.0, 0.0))
    run(twin, 0.05)
    host.send(0, Estop())
    run(twin, 0.01)
    axis = twin.axes[0]
    assert axis.state == AxisState.IDLE and axis.axis_error == AxisError.ESTOP_REQUESTED
    assert plant.velocities()[0] == 0.0
    host.send(0, SetAxisState(AxisState.CLOSED_LOOP_CONTROL))  # refused: error still set
    run(twin, 0.01)
    assert axis.state == AxisState.IDLE and axis.counters["arm_refused"] == 1
    host.send(0, ClearErrors())
    run(twin, 0.01)
    assert axis.axis_error == 0 and axis.state == AxisState.IDLE  # clearing does not re-arm
    host.send(0, SetAxisState(AxisState.CLOSED_LOOP_CONTROL))
    run(twin, 0.01)
    assert axis.armed and axis.input_vel == 0.0  # re-armed from standstill


def test_vel_ramp_and_vel_limit(buses: tuple[can.BusABC, can.BusABC]) -> None:
    twin, host, plant = make(buses, vel_ramp_rate=2.0, watchdog_timeout=0.0)
    arm(twin, host, 0, InputMode.VEL_RAMP)
    host.send(0, SetInputVel(1.0, 0.0))
    run(twin, 0.25)  # 2 turns/s^2 for 0.25 s (the first tick after arming applies the input)
    assert twin.axes[0].vel_setpoint == pytest.approx(0.5, abs=2.0 * DT + 1e-9)
    run(twin, 0.5)
    assert twin.axes[0].vel_setpoint == pytest.approx(1.0)
    host.send(0, SetLimits(0.3, 5.0))
    host.send(0, SetControllerMode(ControlMode.VELOCITY_CONTROL, InputMode.PASSTHROUGH))
    twin.tick(DT)
    assert twin.axes[0].vel_setpoint == pytest.approx(0.3, rel=1e-6)
    assert plant.velocities()[0] == pytest.approx(0.3, rel=1e-6)


def test_requests_are_answered_on_the_same_id(buses: tuple[can.BusABC, can.BusABC]) -> None:
    twin, host, _ = make(buses, encoder_period=0.0, bus_voltage=48.0)
    arm(twin, host, 1)
    host.send(1, SetInputVel(-2.0, 0.0))
    run(twin, 0.5)
    host.drain()
    host.send(1, GetRequest(Cmd.GET_ENCODER_ESTIMATES))
    host.send(0, GetRequest(Cmd.GET_ENCODER_ESTIMATES, remote=False))
    host.send(0, GetRequest(Cmd.GET_BUS_VOLTAGE_CURRENT))
    twin.tick(DT)
    out = [(n, m) for n, m in host.drain() if not isinstance(m, Heartbeat)]
    assert [(n, type(m)) for n, m in out] == [(1, EncoderEstimates), (0, EncoderEstimates), (0, BusVoltageCurrent)]
    est1 = out[0][1]
    assert isinstance(est1, EncoderEstimates)
    assert est1.velocity == pytest.approx(-2.0) and est1.position < -0.9
    assert out[1][1] == EncoderEstimates(0.0, 0.0)
    bus_vi = out[2][1]
    assert isinstance(bus_vi, BusVoltageCurrent) and bus_vi.voltage == 48.0 and bus_vi.current > 0


def test_bad_frames_are_counted_and_change_nothing(buses: tuple[can.BusABC, can.BusABC]) -> None:
    twin, host, plant = make(buses)
    arm(twin, host, 0)
    host.send(0, SetInputVel(1.0, 0.0))
    twin.tick(DT)
    host.send_raw(0x00D, bytes.fromhex("00 00 c0 7f 00 00 00 00"))  # NaN velocity
    host.send_raw(0x00D, bytes.fromhex("00 00 80 3f"))  # short
    host.send_raw(0x007, bytes.fromhex("01"))  # short Set_Axis_State
    host.send_raw(0x01F, b"\x00")  # unknown command
    host.send_raw(0x0AD, bytes(8))  # node 5: not ours
    host.bus.send(can.Message(arbitration_id=0x00D, is_extended_id=True, data=bytes(8)))
    run(twin, 0.05)
    c = twin.counters
    assert (c["malformed"], c["malformed.non_finite"], c["malformed.wrong_length"], c["malformed.unknown_command"]) == (
        4,
        1,
        2,
        1,
    )
    assert c["other_node_frames"] == 1 and c["foreign_frames"] == 1
    assert twin.axes[0].armed and plant.velocities()[0] == 1.0


def test_frames_from_another_device_with_our_id_are_ignored(buses: tuple[can.BusABC, can.BusABC]) -> None:
    twin, host, _ = make(buses)
    host.send(0, Heartbeat(0, AxisState.CLOSED_LOOP_CONTROL))
    run(twin, 0.01)
    assert twin.counters["other_device_frames"] == 1 and twin.axes[0].state == AxisState.IDLE


def test_total_frame_loss_silences_the_bus(buses: tuple[can.BusABC, can.BusABC]) -> None:
    twin, host, _ = make(buses)
    twin.set_frame_loss(1.0, "tx")
    run(twin, 0.3)
    assert host.drain() == []
    assert twin.tx_link.counters["dropped"] > 0


def test_partial_frame_loss_is_seeded(channel: str) -> None:
    counts = []
    for attempt in range(2):
        twin_bus = can.Bus(interface="virtual", channel=f"{channel}-{attempt}")
        host_bus = can.Bus(interface="virtual", channel=f"{channel}-{attempt}")
        try:
            twin, host, _ = make((twin_bus, host_bus), seed=7)
            twin.set_frame_loss(0.5, "tx")
            run(twin, 0.5)
            counts.append(len(host.drain()))
        finally:
            twin_bus.shutdown()
            host_bus.shutdown()
    total = 2 * (5 + 50)  # two nodes, heartbeats and encoder estimates in 0.5 s
    assert counts[0] == counts[1]
    assert 0.3 * total < counts[0] < 0.7 * total


def test_delayed_transmission(buses: tuple[can.BusABC, can.BusABC]) -> None:
    twin, host, _ = make(buses, encoder_period=0.0)
    twin.set_frame_delay(0.05, "tx")
    run(twin, 0.04)
    assert host.drain() == []
    run(twin, 0.02)
    assert len(of(host.drain(), 0, Heartbeat)) == 1


def test_delayed_reception_delays_the_command(buses: tuple[can.BusABC, can.BusABC]) -> None:
    twin, host, plant = make(buses)
    arm(twin, host, 0)
    twin.set_frame_delay(0.1, "rx")
    host.send(0, SetInputVel(1.0, 0.0))
    run(twin, 0.08)
    assert plant.velocities()[0] == 0.0
    run(twin, 0.04)
    assert plant.velocities()[0] == 1.0


def test_silent_node_stops_everything_and_its_watchdog_expires(buses: tuple[can.BusABC, can.BusABC]) -> None:
    twin, host, _ = make(buses, watchdog_timeout=0.1)
    arm(twin, host, 0)
    arm(twin, host, 1)
    host.drain()
    twin.set_silent(1)
    for _ in range(6):
        host.send(0, SetInputVel(0.5, 0.0))
        host.send(1, SetInputVel(0.5, 0.0))
        run(twin, 0.05)
    out = host.drain()
    assert [n for n, _ in out if n == 1] == []
    assert of(out, 0, Heartbeat)[-1] == Heartbeat(0, AxisState.CLOSED_LOOP_CONTROL, 0, 0, 0)
    assert twin.axes[1].axis_error == AxisError.WATCHDOG_TIMER_EXPIRED
    twin.set_silent(1, False)
    run(twin, 0.15)
    assert of(host.drain(), 1, Heartbeat)[-1] == Heartbeat(0x800, AxisState.IDLE, 0, 0, 0)
    with pytest.raises(ValueError, match="no axis with node id 9"):
        twin.set_silent(9)


def test_injected_motor_error_disarms(buses: tuple[can.BusABC, can.BusABC]) -> None:
    twin, host, plant = make(buses)
    arm(twin, host, 0)
    host.send(0, SetInputVel(1.0, 0.0))
    run(twin, 0.05)
    twin.inject_axis_error(0)
    run(twin, 0.15)
    assert of(host.drain(), 0, Heartbeat)[-1] == Heartbeat(0x40, AxisState.IDLE, 1, 0, 0)
    assert plant.velocities()[0] == 0.0
    host.send(0, ClearErrors())
    twin.tick(DT)
    assert twin.axes[0].axis_error == 0 and twin.axes[0].motor_flags == 0


def test_a_rebooted_node_is_idle_and_counts_its_position_from_zero(buses: tuple[can.BusABC, can.BusABC]) -> None:
    twin, host, plant = make(buses)
    arm(twin, host, 0)
    host.send(0, SetInputVel(2.0, 0.0))
    run(twin, 0.5)
    host.send(0, SetInputVel(0.0, 0.0))
    run(twin, 0.1)
    before = of(host.drain(), 0, EncoderEstimates)[-1]
    assert before.position == pytest.approx(1.0, abs=0.05)  # [turns] 2 turns/s for 0.5 s
    twin.reboot(0)
    run(twin, 0.15)
    out = host.drain()
    assert of(out, 0, Heartbeat)[-1] == Heartbeat(0, AxisState.IDLE, 0, 0, 0)
    assert of(out, 0, EncoderEstimates)[-1].position == pytest.approx(0.0, abs=1e-9)
    assert of(out, 1, EncoderEstimates)[-1].position == 0.0  # the other node did not move or reboot
    host.send(0, GetRequest(Cmd.GET_ENCODER_ESTIMATES))
    twin.tick(DT)
    assert of(host.drain(), 0, EncoderEstimates)[-1].position == pytest.approx(0.0, abs=1e-9)
    arm(twin, host, 0)  # the wheel rolls on from the new zero
    host.send(0, SetInputVel(2.0, 0.0))
    run(twin, 0.25)
    assert of(host.drain(), 0, EncoderEstimates)[-1].position == pytest.approx(0.5, abs=0.05)
    assert plant.positions()[0] == pytest.approx(1.5, abs=0.05) and twin.counters["reboots"] == 1


def test_threaded_runner_answers_in_real_time(buses: tuple[can.BusABC, can.BusABC]) -> None:
    twin, host, _ = make(buses)
    with twin:
        first = host.bus.recv(2.0)
    assert first is not None and decode(first).node_id in (0, 1)
    assert twin.counters["tick_errors"] == 0


def test_asyncio_runner_answers(buses: tuple[can.BusABC, can.BusABC]) -> None:
    twin, host, _ = make(buses)

    async def body() -> can.Message | None:
        task = asyncio.create_task(twin.run())
        try:
            for _ in range(200):
                if (frame := host.bus.recv(0.0)) is not None:
                    return frame
                await asyncio.sleep(0.01)
            return None
        finally:
            task.cancel()

    first = asyncio.run(body())
    assert first is not None and decode(first).node_id in (0, 1)


def test_twin_config_matches_the_driver_config() -> None:
    motors = MotorsConfig(
        node_id_left=4,
        node_id_right=7,
        vel_ramp_rate=2 * np.pi * 0.2,
        watchdog_error_bit=0x01000000,
        transmission=WheelTransmission(gear_ratio=3.0, wheel_radius=0.2),
    )
    cfg = twin_config_for(motors, watchdog_timeout=0.2)
    assert cfg.node_ids == (4, 7)
    assert cfg.vel_ramp_rate == pytest.approx(3.0)
    assert cfg.watchdog_error_bit == 0x01000000 and cfg.watchdog_timeout == 0.2


def test_first_order_plant_integrates_exactly() -> None:
    plant = FirstOrderPlant(time_constant=0.1)
    plant.set_setpoints(np.array([1.0, -2.0]))
    for _ in range(10):
        plant.advance(0.03)
    t, tau = 0.3, 0.1
    expected_v = 1.0 - np.exp(-t / tau)
    expected_x = t - tau * (1.0 - np.exp(-t / tau))
    np.testing.assert_allclose(plant.velocities(), [expected_v, -2 * expected_v])
    np.testing.assert_allclose(plant.positions(), [expected_x, -2 * expected_x])


def test_lossy_delay_link() -> None:
    link: LossyDelayLink[int] = LossyDelayLink(delay=0.1)
    for i in range(3):
        link.push(i, now=0.0)
    assert link.pop_due(0.05) == [] and len(link) == 3
    assert link.pop_due(0.1) == [0, 1, 2]
    link.configure(delay=0.0, drop_fraction=1.0)
    assert link.push(9, now=1.0) is False and link.counters["dropped"] == 1
    for bad in ({"drop_fraction": 1.5}, {"delay": -1.0}):
        with pytest.raises(ValueError):
            link.configure(**bad)  # type: ignore[arg-type]
