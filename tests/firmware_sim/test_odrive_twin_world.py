"""The twin's realised wheel speeds drive the World's physics (WorldPlant), and the driver sees the
World's wheels through CAN in SI."""

from __future__ import annotations

import asyncio
import math
import uuid

import can
import numpy as np
import pytest

from firmware_sim.odrive import OdriveTwin, OdriveTwinConfig, WorldPlant
from firmware_sim.truth import RobotTruth
from firmware_sim.world import PhysicsParams, World, load_scenario
from hal.motors import MotorsConfig, create_motor_driver
from hal.motors.odrive_protocol import (
    AxisState,
    ControlMode,
    EncoderEstimates,
    InputMode,
    SetAxisState,
    SetControllerMode,
    SetInputVel,
    decode,
    encode,
)
from robotd.description import RobotDescription, WheelTransmission


def quiet_world(transmission: WheelTransmission | None = None) -> World:
    robot = RobotTruth.from_description(RobotDescription(transmission=transmission or WheelTransmission()))
    return World(load_scenario("env1"), robot=robot, physics=PhysicsParams(disturbance_std=0.0))


def test_world_plant_converts_both_ways() -> None:
    transmission = WheelTransmission(gear_ratio=5.0, wheel_radius=0.18, direction_left=1, direction_right=-1)
    world = quiet_world(transmission)
    plant = WorldPlant(world)
    rim = 0.3
    motor = transmission.rim_speed_to_motor([rim, rim])
    plant.set_setpoints(motor)
    np.testing.assert_allclose(plant.wheel_setpoints, [rim, rim])
    for _ in range(100):
        plant.advance(0.01)
    np.testing.assert_allclose(world.wheel_speeds, [rim, rim], atol=1e-3)
    np.testing.assert_allclose(plant.velocities(), motor, rtol=1e-3)
    np.testing.assert_allclose(plant.positions(), transmission.wheel_angle_to_motor(world.wheel_angles))
    assert plant.positions()[0] > 0 > plant.positions()[1]  # the mirrored motor turns the other way


def test_world_plant_can_leave_stepping_to_someone_else() -> None:
    world = quiet_world()
    plant = WorldPlant(world, step_world=False)
    plant.set_setpoints(np.array([1.0, -1.0]))
    plant.advance(0.5)
    assert world.time == 0.0
    np.testing.assert_allclose(plant.wheel_setpoints, [2 * math.pi * 0.18] * 2)


def test_twin_ticks_move_the_robot_forward() -> None:
    channel = f"world-twin-{uuid.uuid4()}"
    twin_bus = can.Bus(interface="virtual", channel=channel)
    host = can.Bus(interface="virtual", channel=channel)
    try:
        transmission = WheelTransmission()
        world = quiet_world()
        twin = OdriveTwin(twin_bus, WorldPlant(world), OdriveTwinConfig(watchdog_timeout=0.0))
        start = world.robot_pose
        motor = transmission.rim_speed_to_motor([0.3, 0.3])
        for node, velocity in zip((0, 1), motor, strict=True):
            host.send(encode(node, SetControllerMode(ControlMode.VELOCITY_CONTROL, InputMode.PASSTHROUGH)))
            host.send(encode(node, SetAxisState(AxisState.CLOSED_LOOP_CONTROL)))
            host.send(encode(node, SetInputVel(float(velocity), 0.0)))
        for _ in range(200):
            twin.tick(0.01)
        moved = world.robot_pose - start
        # yaw 45 degrees: straight ahead along the diagonal, ~0.3 m/s for 2 s minus the spin-up
        assert moved[0] == pytest.approx(moved[1], abs=1e-6)
        assert math.hypot(moved[0], moved[1]) == pytest.approx(0.6 - 0.3 * 0.08, abs=0.02)
        assert moved[2] == pytest.approx(0.0, abs=1e-9)
        last = {}
        while (frame := host.recv(0.0)) is not None:
            decoded = decode(frame)
            if isinstance(decoded.message, EncoderEstimates):
                last[decoded.node_id] = decoded.message
        seen = transmission.motor_to_rim_speed([last[0].velocity, last[1].velocity])
        np.testing.assert_allclose(seen, [0.3, 0.3], atol=1e-3)
    finally:
        twin_bus.shutdown()
        host.shutdown()


def test_driver_drives_the_world_through_can() -> None:
    channel = f"world-driver-{uuid.uuid4()}"
    twin_bus = can.Bus(interface="virtual", channel=channel)
    config = MotorsConfig(interface="virtual", channel=channel)
    world = quiet_world()
    twin = OdriveTwin(twin_bus, WorldPlant(world), OdriveTwinConfig(tick_period=0.01))
    start = world.robot_pose

    async def body() -> None:
        driver = create_motor_driver(config)
        await driver.configure()
        await driver.activate()
        try:
            for _ in range(20):  # 1 s at 20 Hz, turning left: right wheel faster
                driver.command(0.1, 0.3)
                await asyncio.sleep(0.05)
            state = driver.state()
            assert state.left.velocity == pytest.approx(0.1, abs=0.02)
            assert state.right.velocity == pytest.approx(0.3, abs=0.02)
            assert state.right.position is not None and state.left.position is not None
            assert state.right.position > state.left.position > 0.0
        finally:
            await driver.shutdown()
        for _ in range(100):  # shutdown idles the axes; give the World time to coast to a stop
            if all(a.state == AxisState.IDLE for a in twin.axes.values()) and max(abs(world.wheel_speeds)) < 0.01:
                break
            await asyncio.sleep(0.02)

    with twin:
        asyncio.run(asyncio.wait_for(body(), timeout=20.0))
    twin_bus.shutdown()
    moved = world.robot_pose - start
    assert moved[2] > 0.2  # yawed counter-clockwise (REP-103): left turn
    assert math.hypot(moved[0], moved[1]) > 0.1
    np.testing.assert_allclose(world.wheel_speeds, [0.0, 0.0], atol=0.02)  # idled at shutdown, coasted to a stop
