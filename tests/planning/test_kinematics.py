import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robotd.planning.kinematics import (
    body_points,
    integrate_arc,
    rollout,
    twist_to_wheels,
    wheel_to_twist_matrix,
    wheels_to_twist,
    wrap_angle,
)

D = 0.2  # half track of the paper's robot [m]


def test_wheels_to_twist_eq6():
    # v = (vR + vL)/2 = (0.5 + 0.3)/2; ω = (vR - vL)/(2d) = 0.2/0.4
    v, w = wheels_to_twist([0.3, 0.5], D)
    assert v == pytest.approx(0.4)
    assert w == pytest.approx(0.5)


def test_pure_rotation_and_straight():
    assert wheels_to_twist([-0.2, 0.2], D) == pytest.approx((0.0, 1.0))
    assert wheels_to_twist([0.4, 0.4], D) == pytest.approx((0.4, 0.0))


def test_matrix_matches_functions_and_is_invertible():
    m = wheel_to_twist_matrix(D)
    assert m @ np.array([0.3, 0.5]) == pytest.approx([0.4, 0.5])
    assert abs(np.linalg.det(m)) > 0


@settings(deadline=None)
@given(st.floats(-1, 1), st.floats(-3, 3))
def test_twist_wheels_round_trip(v, w):
    assert wheels_to_twist(twist_to_wheels(v, w, D), D) == pytest.approx((v, w), abs=1e-12)


def test_quarter_circle():
    # v = 0.5, ω = 0.5 for π s: radius 1, heading turns by π/2 from 0: ends at (1, 1)
    p = integrate_arc([0.0, 0.0, 0.0], 0.5, 0.5, math.pi)
    assert p == pytest.approx([1.0, 1.0, math.pi / 2], abs=1e-12)


def test_arc_from_rotated_start():
    # start heading π/2 at (1, 0), turning left with radius 1 about (0, 0) for a quarter: ends at (0, 1) facing π
    p = integrate_arc([1.0, 0.0, math.pi / 2], 1.0, 1.0, math.pi / 2)
    assert p[:2] == pytest.approx([0.0, 1.0], abs=1e-12)
    assert abs(wrap_angle(p[2] - math.pi)) < 1e-12


def test_straight_line_limit_is_continuous():
    straight = integrate_arc([1.0, 2.0, 0.3], 0.5, 0.0, 2.0)
    assert straight == pytest.approx([1 + math.cos(0.3), 2 + math.sin(0.3), 0.3])
    tiny = integrate_arc([1.0, 2.0, 0.3], 0.5, 1e-9, 2.0)
    assert tiny == pytest.approx(straight, abs=1e-8)
    small = integrate_arc([1.0, 2.0, 0.3], 0.5, 1e-4, 2.0)
    exact = [1 + (0.5 / 1e-4) * (math.sin(0.3 + 2e-4) - math.sin(0.3)), 2 - (0.5 / 1e-4) * (math.cos(0.3 + 2e-4) - math.cos(0.3))]
    assert small[:2] == pytest.approx(exact, abs=1e-9)


@settings(deadline=None)
@given(st.floats(-0.5, 0.5), st.floats(-2, 2), st.floats(-math.pi, math.pi))
def test_rollout_equals_repeated_arcs(v, w, th):
    start = np.array([0.5, -1.0, th])
    poses = rollout(start, np.array([[v, w]]), 0.1, 12)[0]
    p = start
    for k in range(12):
        p = integrate_arc(p, v, w, 0.1)
        assert poses[k][:2] == pytest.approx(p[:2], abs=1e-9)
        assert abs(wrap_angle(poses[k][2] - p[2])) < 1e-9


def test_rollout_sequences_hold_each_segment():
    seq = np.array([[[0.5, 0.0], [0.0, 1.0]]])  # straight for 5 steps, then turn in place
    poses = rollout([0, 0, 0], seq, 0.1, 10)[0]
    assert poses[4] == pytest.approx([0.25, 0.0, 0.0])
    assert poses[9][:2] == pytest.approx([0.25, 0.0])
    assert poses[9][2] == pytest.approx(0.5)


def test_body_points():
    pts = body_points(np.array([1.0, 1.0, math.pi / 2]), [-0.25, 0.0, 0.25])
    assert pts == pytest.approx(np.array([[1.0, 0.75], [1.0, 1.0], [1.0, 1.25]]))
