"""Drive physics: first-order response, limits, the seeded disturbance, slip, encoders, the arc."""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_sim.world import PhysicsParams, World
from robotd.planning.kinematics import integrate_arc

from .world_helpers import quiet, scenario, world


def test_first_order_response_without_limits_binding() -> None:
    tau = 0.2
    w = world(physics=quiet(wheel_time_constant=tau, wheel_accel_max=100.0, wheel_torque_max=100.0))
    u = 0.3
    w.step(0.1, [u, u])  # RK4 on the first-order lag: within 1e-6 of the closed form
    assert w.wheel_speeds == pytest.approx([u * (1 - math.exp(-0.1 / tau))] * 2, rel=1e-6)
    w.step(0.4, [u, u])
    assert w.wheel_speeds == pytest.approx([u * (1 - math.exp(-0.5 / tau))] * 2, rel=1e-6)


def test_acceleration_limit_caps_the_slope() -> None:
    w = world(physics=quiet(wheel_time_constant=0.01, wheel_accel_max=0.5, wheel_torque_max=100.0))
    w.step(0.2, [0.5, -0.5])
    assert w.wheel_speeds == pytest.approx([0.1, -0.1], rel=1e-9)  # 0.5 m/s^2 for 0.2 s


def test_torque_limit_caps_the_force() -> None:
    p = quiet(wheel_time_constant=0.01, wheel_accel_max=100.0, wheel_torque_max=0.09, damping=0.0)
    w = world(physics=p)
    w.step(0.1, [0.5, 0.5])
    # F = 0.09 N m / 0.18 m = 0.5 N on half of 2.5 kg: a = 0.4 m/s^2
    assert w.wheel_speeds == pytest.approx([0.04, 0.04], rel=1e-9)


def test_setpoints_are_clamped_to_the_motor_limit() -> None:
    w = world(physics=quiet(wheel_speed_max=0.4))
    w.step(3.0, [2.0, 2.0])
    assert w.wheel_speeds == pytest.approx([0.4, 0.4], rel=1e-6)


def test_straight_and_arc_motion_match_the_kinematics() -> None:
    p = quiet(wheel_time_constant=1e-3, wheel_accel_max=1e4, wheel_torque_max=1e4)
    w = world(physics=p)
    w.step(4.0, [0.25, 0.25])
    lost = 0.25 * 1e-3  # a first-order lag of tau trails the set-point by u tau
    assert w.robot_pose == pytest.approx([3.0 - lost, 5.0, 0.0], abs=1e-6)
    assert w.distance_travelled == pytest.approx(1.0 - lost, abs=1e-6)
    assert w.wheel_angles == pytest.approx([(1.0 - lost) / 0.18] * 2, abs=1e-5)
    w2 = world(physics=p)
    w2.step(0.5, [0.1, 0.3])  # spin up; then v = 0.2 m/s, omega = 0.2 / 0.4 = 0.5 rad/s exactly
    before = w2.robot_pose
    w2.step(2.0, [0.1, 0.3])
    assert w2.robot_pose == pytest.approx(integrate_arc(before, 0.2, 0.5, 2.0), abs=1e-9)


def test_disturbance_is_seeded_time_varying_and_reproducible() -> None:
    sc = scenario()
    p = PhysicsParams(disturbance_std=0.3)
    runs = []
    for seed in (1, 1, 2):
        w = World(sc, seed=seed, physics=p)
        speeds = []
        for _ in range(50):
            w.step(0.1, [0.3, 0.3])
            speeds.append(w.wheel_speeds)
        runs.append(np.array(speeds))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.allclose(runs[0], runs[2])
    err = runs[0][20:] - 0.3  # after the rise: a random, time-varying error, not a constant
    assert np.std(err) > 1e-3
    assert np.max(np.abs(err)) < 0.15
    assert not np.allclose(err[:, 0], err[:, 1])  # each wheel has its own disturbance


def test_a_stopped_wheel_is_held_against_the_disturbance() -> None:
    w = World(scenario(), seed=3, physics=PhysicsParams(disturbance_std=0.3))
    for _ in range(100):
        w.step(0.1, [0.0, 0.0])
    assert np.all(np.abs(w.wheel_speeds) < 0.01 + 1e-9)
    assert w.distance_travelled < 0.05


def test_slip_shortens_the_ground_distance_but_not_the_encoder_count() -> None:
    base = dict(disturbance_std=0.0, wheel_time_constant=1e-3, wheel_accel_max=1e3, wheel_torque_max=1e3)
    no_slip = World(scenario(), seed=5, physics=PhysicsParams(**base))
    slip = World(scenario(), seed=5, physics=PhysicsParams(slip_std=0.2, slip_correlation_time=0.2, **base))
    for w in (no_slip, slip):
        w.step(10.0, [0.3, 0.3])
    np.testing.assert_allclose(no_slip.wheel_angles, slip.wheel_angles)
    assert abs(slip.distance_travelled - no_slip.distance_travelled) > 1e-3


def test_encoder_noise_only_on_the_reading() -> None:
    w = World(scenario(), seed=0, physics=PhysicsParams(disturbance_std=0.0, encoder_noise_std=0.01))
    w.step(2.0, [0.2, 0.2])
    reads = np.array([w.encoder_speeds() for _ in range(200)])
    assert np.std(reads[:, 0]) == pytest.approx(0.01, rel=0.25)
    np.testing.assert_allclose(reads.mean(axis=0), w.wheel_speeds, atol=0.003)
    assert np.array_equal(world().encoder_speeds(), world().wheel_speeds)


def test_bad_steps_are_counted_not_raised() -> None:
    w = world()
    w.step(math.nan, [0.1, 0.1])
    w.step(-0.1, [0.1, 0.1])
    assert w.time == 0.0
    w.step(0.1, [math.inf, 0.1])
    w.step(0.1, "fast")  # type: ignore[arg-type]
    w.step(0.1, [0.1, 0.1, 0.1])
    assert w.rejected_steps == 5
    assert w.time == pytest.approx(0.3)
    assert np.all(w.wheel_speeds == 0.0)


def test_physics_params_reject_unknown_keys() -> None:
    with pytest.raises(ValueError, match="wheel_tau"):
        PhysicsParams(wheel_tau=0.1)  # type: ignore[call-arg]


@pytest.mark.parametrize("substep", [0.01, 0.05])
def test_a_standing_wheel_commanded_to_zero_is_held_against_the_disturbance(substep: float) -> None:
    """Static friction: an idle robot does not creep under the wheel disturbance (a coarse
    substep used to let each substep's disturbance kick exceed the holding speed)."""
    w = world(physics=PhysicsParams(substep=substep, disturbance_std=0.3))
    start = w.robot_pose.copy()
    w.step(30.0, [0.0, 0.0])
    assert w.robot_pose == pytest.approx(start, abs=1e-9)
    assert w.wheel_speeds == pytest.approx([0.0, 0.0])
