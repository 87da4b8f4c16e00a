"""The twin is a witness, not a mirror: a robot description that is wrong shows in the figures.

Each test simulates a robot that differs from what robotd believes by a known amount (the twin's
`TruthOverride`: a scenario's [truth] table or the twin's own models) and measures the error the
product makes against the twin's ground truth: odometry drift for a 2 % wheel-radius error, the
camera's obstacle-centre error for a 1 degree pitch error, and for an uncalibrated lens. With the
neutral override the same measurement stays small; if the twin were made to share robotd's model
again (the driver's transmission, perception's camera model), the error would vanish and the
tests would fail.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_sim.camera.lens import TwinCamera
from firmware_sim.camera.renderer import CameraRenderer, RenderParams
from firmware_sim.odrive import WorldPlant
from firmware_sim.truth import CameraTruth, RobotTruth, TruthOverride
from firmware_sim.world import World
from robotd.bench.perception_accuracy import Case, run_case
from robotd.description import CameraModelParams, RobotDescription
from robotd.perception.camera_model import CameraModel
from robotd.perception.camera_obstacles import CameraPerceptionParams
from robotd.service.odometry import Odometry

from .world_helpers import quiet, scenario

PERIOD = 0.1  # [s] control period of the drive loop
DESCRIBED = RobotDescription()  # what robotd believes


# --------------------------------------------------------------------------- wheel radius


def drive_with_odometry(truth: dict[str, float] | None) -> tuple[World, list[float], list[float]]:
    """Drive 20 s straight at 0.3 m/s through the twin's wheels, exactly as the daemon
    would: the driver's conversion (the described transmission) to motor turns/s and back from
    the encoder turns, robotd's odometry on the wheel angles. Returns the world, the odometry
    position error against the true pose [m] and the true distance driven [m], per period."""
    sc = scenario(truth=truth or {})
    world = World(sc, seed=0, physics=quiet())  # the robot: the description + the scenario's [truth]
    plant = WorldPlant(world)  # the twin's own motor <-> wheel conversion, with the true radius
    tr = DESCRIBED.transmission
    odo = Odometry(tr.wheel_radius, DESCRIBED.body.half_track, world.robot_pose)
    odo.update(*(float(a) for a in tr.motor_to_wheel_angle(plant.positions())), world.time)  # the baseline
    errors, travelled = [], []
    for _ in range(200):
        plant.set_setpoints(tr.rim_speed_to_motor((0.3, 0.3)))
        plant.advance(PERIOD)
        left, right = tr.motor_to_wheel_angle(plant.positions())
        odo.update(float(left), float(right), world.time)
        errors.append(float(np.hypot(*(odo.pose[:2] - world.robot_pose[:2]))))
        travelled.append(world.distance_travelled)
    return world, errors, travelled


def test_a_2_percent_wheel_radius_error_shows_as_growing_odometry_drift() -> None:
    world, errors, travelled = drive_with_odometry({"wheel_radius_scale": 1.02})
    # the twin's wheel is its own number (the scenario's override), not the described one
    assert world.robot.wheel_radius == pytest.approx(1.02 * DESCRIBED.transmission.wheel_radius)
    assert world.robot.wheel_radius != pytest.approx(DESCRIBED.transmission.wheel_radius)
    # odometry counts 1/1.02 of every metre: the drift grows with the distance, about 2 % of it
    assert errors[99] == pytest.approx(travelled[99] * (1.0 - 1.0 / 1.02), rel=0.15)
    assert errors[199] > 1.8 * errors[99] > 0.05
    assert errors[199] == pytest.approx(travelled[199] * (1.0 - 1.0 / 1.02), rel=0.15)


def test_the_described_wheel_radius_gives_no_drift() -> None:
    world, errors, travelled = drive_with_odometry(None)
    assert world.robot.wheel_radius == DESCRIBED.transmission.wheel_radius
    assert travelled[199] > 5.5
    assert max(errors) < 0.005  # [m] over 6 m: the twin's RK4 and robotd's exact arc agree


# --------------------------------------------------------------------------- camera


CASES = [Case("circle", 0.35, r, b, 1) for r in (2.0, 3.0, 4.0) for b in (-0.3, 0.0, 0.3)]


def centre_errors(truth: CameraTruth, perceived: CameraModelParams, cases: list[Case] = CASES) -> dict[float, float]:
    """Mean obstacle-centre error [m] per range [m]: the twin renders with `truth`, perception
    (robotd's detector and circle fitter) back-projects with its calibration `perceived`."""
    renderer = CameraRenderer(TwinCamera(truth), RenderParams(), seed=11)
    model = CameraModel(perceived)
    out: dict[float, list[float]] = {}
    for case in cases:
        result = run_case(case, model, renderer, CameraPerceptionParams(max_range=6.5))
        assert result.detected, case
        out.setdefault(case.range, []).append(result.centre_error)
    return {r: float(np.mean(e)) for r, e in out.items()}


@pytest.fixture(scope="module")
def calibrated() -> dict[float, float]:
    return centre_errors(CameraTruth.from_description(DESCRIBED.camera), DESCRIBED.camera)


def test_a_1_degree_camera_pitch_error_moves_the_obstacle_centres(calibrated: dict[float, float]) -> None:
    truth = CameraTruth.from_description(DESCRIBED.camera, TruthOverride(camera_pitch_offset_deg=1.0))
    # the twin's camera is its own: 1 degree steeper than the description says
    assert math.degrees(truth.pitch) == pytest.approx(DESCRIBED.camera.pitch_deg + 1.0)
    tilted = centre_errors(truth, DESCRIBED.camera)
    for r in (2.0, 3.0, 4.0):
        assert tilted[r] > calibrated[r] + 0.05, (r, tilted, calibrated)
    # the floor's depression angle shrinks with range: the same 1 degree costs more far away
    assert tilted[4.0] - calibrated[4.0] > 2.0 * (tilted[2.0] - calibrated[2.0])


def test_the_calibrated_camera_finds_the_centres(calibrated: dict[float, float]) -> None:
    assert max(calibrated.values()) < 0.15  # [m], with the lens distortion removed by perception


def test_perception_must_be_calibrated_for_the_lens(calibrated: dict[float, float]) -> None:
    """The twin's lens distorts (the description's k1); a perception that ignores it misplaces
    off-axis obstacles."""
    truth = CameraTruth.from_description(DESCRIBED.camera)
    assert truth.distortion[0] == DESCRIBED.camera.k1 != 0.0
    off_axis = [Case("circle", 0.35, r, b, 1) for r in (2.5, 3.5) for b in (-0.8, 0.8)]
    ignoring = centre_errors(truth, DESCRIBED.camera.model_copy(update={"k1": 0.0}), off_axis)
    calibrated_off_axis = centre_errors(truth, DESCRIBED.camera, off_axis)
    for r in (2.5, 3.5):
        assert ignoring[r] > calibrated_off_axis[r] + 0.02, (ignoring, calibrated_off_axis)


def test_the_rig_simulates_the_robot_its_overrides_describe() -> None:
    """SimRigConfig.truth and the scenario's [truth] both change the rig's robot; the drivers'
    sections (what robotd believes) stay as configured."""
    from firmware_sim.rig import SimRig, SimRigConfig

    sc = scenario(truth={"camera_pitch_offset_deg": 1.0})
    rig = SimRig(sc, SimRigConfig(truth=TruthOverride(wheel_radius_scale=1.02), physics=quiet()))
    assert rig.world.robot is rig.robot
    assert rig.robot.wheel_radius == pytest.approx(1.02 * rig.config.motors.transmission.wheel_radius)
    assert rig.robot.camera is not None
    assert math.degrees(rig.robot.camera.pitch) == pytest.approx(rig.config.camera_model.pitch_deg + 1.0)
    assert rig.config.description == RobotDescription()
    plain = SimRig(scenario(), SimRigConfig(physics=quiet()))
    assert plain.robot == RobotTruth.from_description(RobotDescription())


def _odometry_drift_over_can(truth: TruthOverride) -> tuple[float, float]:
    """The daemon's real path: hal's ODrive driver on a virtual CAN bus to the rig's ODrive twin,
    robotd's odometry on the driver's wheel angles; 3 s straight at 0.3 m/s. Returns (odometry
    distance, true distance) [m]."""
    import asyncio
    import uuid

    from firmware_sim.rig import SimRig, SimRigConfig
    from hal.motors import MotorsConfig, create_motor_driver

    motors = MotorsConfig(interface="virtual", channel=f"witness-{uuid.uuid4()}")
    config = SimRigConfig(motors=motors, truth=truth, camera_enabled=False, physics=quiet())
    with SimRig(scenario(), config) as rig:

        async def body() -> tuple[float, float]:
            driver = create_motor_driver(motors)
            await driver.configure()
            await driver.activate()
            try:
                await asyncio.sleep(0.1)
                s0, t0 = driver.state(), rig.truth()
                assert s0.left.position is not None and s0.right.position is not None
                odo = Odometry(motors.transmission.wheel_radius, DESCRIBED.body.half_track, t0.pose)
                odo.update(s0.left.position, s0.right.position)
                for _ in range(60):
                    driver.command(0.3, 0.3)
                    await asyncio.sleep(0.05)
                    s = driver.state()
                    odo.update(s.left.position, s.right.position)
                for _ in range(20):  # stop, so the last encoder estimates and the truth agree in time
                    driver.command(0.0, 0.0)
                    await asyncio.sleep(0.05)
                s = driver.state()
                odo.update(s.left.position, s.right.position)
                t1 = rig.truth()
                return odo.distance, float(np.hypot(t1.pose[0] - t0.pose[0], t1.pose[1] - t0.pose[1]))
            finally:
                await driver.shutdown()

        return asyncio.run(asyncio.wait_for(body(), timeout=30.0))


def test_the_wheel_radius_error_shows_through_the_real_can_path() -> None:
    odo, true = _odometry_drift_over_can(TruthOverride(wheel_radius_scale=1.02))
    assert true > 0.6
    assert odo == pytest.approx(true / 1.02, rel=0.005)  # 2 % short, whatever the timing
    odo_ok, true_ok = _odometry_drift_over_can(TruthOverride())
    assert odo_ok == pytest.approx(true_ok, rel=0.005)
