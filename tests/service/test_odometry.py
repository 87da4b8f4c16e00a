"""Wheel odometry against hand-computed arcs, and its handling of bad readings; pose history."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robotd.service.odometry import Odometry, PoseHistory

R = 0.18  # wheel radius [m]
D = 0.2  # half track [m]


def _odo(pose=(0.0, 0.0, 0.0), max_step: float = 5.0) -> Odometry:
    o = Odometry(R, D, pose, max_step=max_step)
    o.update(0.0, 0.0)  # baseline
    return o


def test_straight_line_along_the_heading() -> None:
    o = _odo((1.0, 2.0, math.pi / 2))
    turns = 1.0 / R  # both wheels roll 1 m
    assert o.update(turns, turns)
    assert o.pose == pytest.approx([1.0, 3.0, math.pi / 2], abs=1e-12)
    assert o.distance == pytest.approx(1.0)


def test_turn_in_place() -> None:
    o = _odo()
    # right wheel forward, left backward, each 0.1 m: dθ = 0.2 / (2 * 0.2) = 0.5 rad, no translation
    assert o.update(-0.1 / R, 0.1 / R)
    assert o.pose == pytest.approx([0.0, 0.0, 0.5], abs=1e-12)
    assert o.distance == pytest.approx(0.0)


def test_quarter_circle_by_hand() -> None:
    # radius of the arc ρ = 1 m: s_L = (ρ - d) θ, s_R = (ρ + d) θ with θ = π/2
    o = _odo()
    theta = math.pi / 2
    s_l, s_r = (1.0 - D) * theta, (1.0 + D) * theta
    assert o.update(s_l / R, s_r / R)
    # start at the origin heading +x, turning left around (0, 1): ends at (1, 1) heading +y
    assert o.pose == pytest.approx([1.0, 1.0, math.pi / 2], abs=1e-12)
    assert o.distance == pytest.approx(theta)


def test_many_small_steps_equal_one_big_one_on_a_circle() -> None:
    one, many = _odo(), _odo()
    theta, n = 1.2, 50
    s_l, s_r = (2.0 - D) * theta, (2.0 + D) * theta
    one.update(s_l / R, s_r / R)
    for k in range(1, n + 1):
        many.update(k / n * s_l / R, k / n * s_r / R)
    assert many.pose == pytest.approx(one.pose, abs=1e-9)


def test_backwards_is_negative_motion_but_positive_distance() -> None:
    o = _odo((0.0, 0.0, 0.0))
    o.update(-0.3 / R, -0.3 / R)
    assert o.pose == pytest.approx([-0.3, 0.0, 0.0], abs=1e-12)
    assert o.distance == pytest.approx(0.3)


def test_bad_readings_do_not_move_the_pose() -> None:
    o = _odo((1.0, 1.0, 0.0))
    assert not o.update(None, 1.0)
    assert not o.update(math.nan, 1.0)
    assert not o.update(math.inf, 1.0)
    assert o.pose == pytest.approx([1.0, 1.0, 0.0])
    assert o.counters["missing"] == 1 and o.counters["non_finite"] == 2
    # the next good reading continues from the last good one
    assert o.update(0.5 / R, 0.5 / R)
    assert o.pose == pytest.approx([1.5, 1.0, 0.0])


def test_a_jump_rebaselines_instead_of_teleporting() -> None:
    o = _odo(max_step=0.5)
    assert not o.update(100.0, 100.0)  # 18 m in one cycle: an encoder reset, not motion
    assert o.counters["jumps"] == 1
    assert o.pose == pytest.approx([0.0, 0.0, 0.0])
    assert o.update(100.0 + 0.2 / R, 100.0 + 0.2 / R)
    assert o.pose == pytest.approx([0.2, 0.0, 0.0])


def test_a_late_reading_is_not_a_jump_when_the_wheels_could_roll_that_far() -> None:
    o = Odometry(R, D, (0.0, 0.0, 0.0), max_step=0.5, max_wheel_speed=0.5)
    o.update(0.0, 0.0, 10.0)
    assert o.update(0.7 / R, 0.7 / R, 11.5)  # 0.7 m in a 1.5 s cycle of a slow computer: motion
    assert o.pose == pytest.approx([0.7, 0.0, 0.0])
    assert not o.update(0.7 / R + 2.0 / R, 0.7 / R + 2.0 / R, 11.6)  # 2 m in 0.1 s: a jump
    assert o.counters["jumps"] == 1 and o.pose == pytest.approx([0.7, 0.0, 0.0])


def test_rebase_after_a_driver_restart() -> None:
    o = _odo()
    o.update(0.1 / R, 0.1 / R)
    o.rebase()
    assert not o.update(0.0, 0.0)  # the new driver's positions start over: only a baseline
    assert o.update(0.1 / R, 0.1 / R)
    assert o.pose == pytest.approx([0.2, 0.0, 0.0])
    assert o.counters["rebases"] == 1


def test_first_reading_is_only_a_baseline_and_yaw_wraps() -> None:
    o = Odometry(R, D, (0.0, 0.0, 3.0))
    assert not o.update(5.0, 5.0)
    assert o.update(5.0 - 0.1 / R, 5.0 + 0.1 / R)  # +0.5 rad
    assert o.pose[2] == pytest.approx(3.5 - 2 * math.pi)
    with pytest.raises(ValueError):
        Odometry(R, D, (0.0, math.nan, 0.0))


def test_pose_history_interpolates_and_clamps() -> None:
    h = PoseHistory(maxlen=4)
    assert h.at(1.0) is None
    h.add(1.0, (0.0, 0.0, 3.1))
    h.add(2.0, (1.0, 2.0, -3.1))  # yaw crosses ±π: the short way round
    h.add(2.0, (1.0, 2.0, -3.1))
    h.add(1.5, (9.0, 9.0, 0.0))  # older than the newest: ignored
    h.add(3.0, (math.nan, 0.0, 0.0))  # not finite: ignored
    mid = h.at(1.5)
    assert mid[:2] == pytest.approx([0.5, 1.0])
    assert abs(abs(mid[2]) - math.pi) < 1e-6
    assert h.at(0.0) == pytest.approx([0.0, 0.0, 3.1])
    assert h.at(9.0) == pytest.approx(np.array([1.0, 2.0, -3.1]))
