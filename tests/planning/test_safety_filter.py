import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from robotd.description import RobotParams
from robotd.planning.kinematics import body_points, wheels_to_twist
from robotd.planning.obstacles import ObstacleSet, pseudo_distance
from robotd.planning.params import SafetyFilterParams
from robotd.planning.safety_filter import SafetyFilter, brake, sigmoid_scaling

ROBOT = RobotParams()
PERIOD = 0.1


def make_filter(**kw):
    return SafetyFilter(SafetyFilterParams(**kw), ROBOT, PERIOD)


def test_sigmoid_eq15_as_printed():
    # ξ = v / (1 + exp(-a (d - d0))) for d <= d0, else 0; v = 0.4, d0 = 3.564, a = 2 (figure 3's setting)
    assert sigmoid_scaling(3.564, 3.564, 2.0, 0.4) == pytest.approx(0.2)
    assert sigmoid_scaling(2.564, 3.564, 2.0, 0.4) == pytest.approx(0.4 / (1 + math.exp(2.0)))
    assert sigmoid_scaling(3.6, 3.564, 2.0, 0.4) == 0.0
    assert sigmoid_scaling(-1e6, 0.8, 2.0, 0.4) == pytest.approx(0.0)


def test_brake_keeps_the_arc_and_respects_the_deceleration():
    u = brake([0.2, 0.4], 1.5, 0.1)
    assert u == pytest.approx([0.2 * (1 - 0.15 / 0.4), 0.4 * (1 - 0.15 / 0.4)])
    assert brake([0.05, -0.1], 1.5, 0.1) == pytest.approx([0.0, 0.0])
    assert brake([np.nan, 0.1], 1.5, 0.1) == pytest.approx([0.0, 0.0])


def test_free_space_passes_the_command_through():
    res = make_filter().filter([0, 0, 0], [0.3, 0.35], [0.3, 0.3], ObstacleSet.empty())
    assert res.status == "passed" and res.u == pytest.approx([0.3, 0.35], abs=1e-5)


def test_clips_to_wheel_and_acceleration_limits():
    res = make_filter().filter([0, 0, 0], [2.0, -2.0], [0.0, 0.0], ObstacleSet.empty())
    a_dt = ROBOT.wheel_accel_max * PERIOD
    assert res.u == pytest.approx([a_dt, -a_dt], abs=1e-5)


def test_slows_down_towards_a_close_obstacle():
    # obstacle ahead of the front circle, robot driving at it: D must not fall faster than γD
    obs = ObstacleSet.circles([[0.95, 0.0]], 0.3).inflated(ROBOT.inflation)
    res = make_filter().filter([0, 0, 0], [0.5, 0.5], [0.25, 0.25], obs)
    assert res.status == "modified"
    v, _ = wheels_to_twist(res.u, ROBOT.half_track)
    # front point at 0.25, obstacle centre 0.95, R = 0.3 + inflation: the gauge G = 0.7 / R - 1,
    # ∇G·ṗ = -v / R >= -γ G
    r = 0.3 + ROBOT.inflation
    g = 0.7 / r - 1
    assert v == pytest.approx(2.0 * g * r, abs=1e-4)
    # from 0.45 m/s the deceleration limit cannot get there in one period: brake
    assert make_filter().filter([0, 0, 0], [0.5, 0.5], [0.45, 0.45], obs).status == "braking"


def test_a_steep_wall_half_a_metre_ahead_does_not_slow_the_robot():
    # a wall (m = n = 10, as the maze's) whose inflated face is 0.5 m ahead of the front circle:
    # D = F - 1 there is ~1e6 with a gradient ~1e7, and a constraint on D itself held the robot
    # below 0.1 m/s; the gauge's constraint allows γ x 0.5 m/s of approach
    half = float(ObstacleSet.superquadrics([[0.0, 0.0]], [[0.15, 3.0]], [[10.0, 10.0]], 0.0).inflated(ROBOT.inflation).semi_axes[0, 0])
    x = float(np.max(ROBOT.circle_offsets)) + 0.5 + half
    wall = ObstacleSet.superquadrics([[x, 0.0]], [[0.15, 3.0]], [[10.0, 10.0]], 0.0).inflated(ROBOT.inflation)
    res = make_filter().filter([0, 0, 0], [0.35, 0.35], [0.25, 0.25], wall)
    assert res.status == "passed" and res.u == pytest.approx([0.35, 0.35], abs=1e-4)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_input_brakes_and_says_why(bad):
    f = make_filter()
    assert f.filter([0, bad, 0], [0.3, 0.3], [0.3, 0.3], ObstacleSet.empty()).reason == "non-finite pose"
    r = f.filter([0, 0, 0], [bad, 0.3], [0.3, 0.3], ObstacleSet.empty())
    assert r.status == "braking" and "planner command" in r.reason
    obs = ObstacleSet.circles([[bad, 0.0]], 0.3)
    r = f.filter([0, 0, 0], [0.3, 0.3], [0.3, 0.3], obs)
    assert r.status == "braking" and "obstacle" in r.reason
    assert r.u == pytest.approx(brake([0.3, 0.3], ROBOT.wheel_accel_max, PERIOD))


def test_infeasible_qp_for_static_obstacles_brakes():
    # too fast for the deceleration limit to keep the barrier: brake along the arc
    obs = ObstacleSet.circles([[0.95, 0.0]], 0.3).inflated(ROBOT.inflation)
    res = make_filter().filter([0, 0, 0], [0.5, 0.5], [0.45, 0.45], obs)
    assert res.status == "braking" and res.reason.startswith("QP")
    assert res.u == pytest.approx(brake([0.45, 0.45], ROBOT.wheel_accel_max, PERIOD))


def test_a_moving_obstacle_closing_in_faster_than_the_limits_allow_is_evaded_not_waited_for():
    # a standing robot, an obstacle coming up from behind faster than the acceleration limit lets
    # the robot get away: no command keeps the barrier, and braking would stand and wait to be
    # hit; the least-violating command within the limits drives away from it
    obs = ObstacleSet.circles([[-0.75, 0.0]], 0.3, velocity=[[0.5, 0.0]]).inflated(ROBOT.inflation)
    f = make_filter()
    res = f.filter([0, 0, 0], [0.0, 0.0], [0.0, 0.0], obs)
    assert res.status == "evading" and "moving obstacle" in res.reason
    v, w = wheels_to_twist(res.u, ROBOT.half_track)
    a_dt = ROBOT.wheel_accel_max * PERIOD
    assert v == pytest.approx(a_dt, abs=1e-9) and w == pytest.approx(0.0, abs=1e-9)  # away at the limit
    # the same obstacle standing still: standing is feasible, nothing to evade
    still = ObstacleSet.circles([[-0.75, 0.0]], 0.3).inflated(ROBOT.inflation)
    assert f.filter([0, 0, 0], [0.0, 0.0], [0.0, 0.0], still).status in ("passed", "modified")


state = st.tuples(
    st.floats(-2.0, 2.0),  # obstacle x
    st.floats(-2.0, 2.0),  # obstacle y
    st.floats(0.05, 0.8),  # obstacle radius
    st.floats(-math.pi, math.pi),  # robot yaw
    st.floats(-0.5, 0.5),  # u_prev left
    st.floats(-0.5, 0.5),  # u_prev right
    st.floats(-1.0, 1.0),  # u_ref left
    st.floats(-1.0, 1.0),  # u_ref right
)


@settings(max_examples=300, deadline=None)
@given(state)
def test_qp_output_respects_the_wheel_limits(s):
    ox, oy, r, yaw, pl, pr, rl, rr = s
    obs = ObstacleSet.circles([[ox, oy]], r).inflated(ROBOT.inflation)
    res = make_filter().filter([0, 0, yaw], [rl, rr], [pl, pr], obs)
    assert np.all(np.abs(res.u) <= ROBOT.wheel_speed_max + 1e-6)
    if res.status != "braking":
        assert np.all(np.abs(res.u - [pl, pr]) <= ROBOT.wheel_accel_max * PERIOD + 1e-6)


@settings(max_examples=300, deadline=None)
@given(state, st.floats(0.0, 1.0), st.floats(0.0, 1.0))
def test_one_step_prediction_keeps_positive_pseudo_distance_positive(s, sx, sy):
    """For every constrained (point, obstacle) pair with D > 0 now, the Euler one-step prediction of
    the point under the filtered command keeps D > 0 (convexity of D: D(p + ṗΔt) >= (1 - γΔt) D)."""
    ox, oy, r, yaw, pl, pr, rl, rr = s
    obs = ObstacleSet.superquadrics([[ox, oy]], [[r + sx, r + sy]], [[1.0 + 3 * sx, 1.0 + 3 * sy]], yaw * 0.5).inflated(
        ROBOT.inflation
    )
    pose = np.array([0.0, 0.0, yaw])
    pts = body_points(pose, ROBOT.circle_offsets)
    d_now = pseudo_distance(pts, obs)[:, 0]
    assume(np.all(d_now > 1e-3))
    res = make_filter().filter(pose, [rl, rr], [pl, pr], obs)
    if res.status == "braking":
        return  # an infeasible QP brakes; that path is tested separately
    v, w = wheels_to_twist(res.u, ROBOT.half_track)
    off = np.asarray(ROBOT.circle_offsets)
    vel = np.stack([v * math.cos(yaw) - off * w * math.sin(yaw), v * math.sin(yaw) + off * w * math.cos(yaw)], axis=1)
    d_next = pseudo_distance(pts + vel * PERIOD, obs)[:, 0]
    assert np.all(d_next > 0)


def test_inside_the_margin_standing_still_stays_feasible_and_backing_out_is_allowed():
    # the front circle already inside the inflated obstacle (D < 0), the robot at rest
    obs = ObstacleSet.circles([[0.7, 0.0]], 0.3).inflated(ROBOT.inflation)
    f = make_filter()
    hold = f.filter([0, 0, 0], [0.0, 0.0], [0.0, 0.0], obs)
    assert hold.h < 0 and hold.status != "braking" and hold.u == pytest.approx([0, 0], abs=1e-5)
    # driving on into it is refused, turning away is not
    on = f.filter([0, 0, 0], [0.3, 0.3], [0.0, 0.0], obs)
    assert wheels_to_twist(on.u, ROBOT.half_track)[0] <= 1e-5
    turn = f.filter([0, 0, 0], [-0.1, 0.1], [0.0, 0.0], obs)
    assert turn.status != "braking"


@pytest.mark.parametrize("x", [-0.276, -0.033, 0.0, 0.19])
def test_backing_along_walls_the_robot_is_inside_the_margins_of_is_not_held_still(x: float) -> None:
    # a slot: two long straight walls (exponent 10) either side, the body circles inside both
    # margins; backing straight out moves along them and goes no deeper into either (their D
    # changes by ~1e-14: rounding), so the filter must let it through, not stop it by that sign
    half = ROBOT.inflation - 0.02 + 0.05
    walls = ObstacleSet.superquadrics([[0.0, half], [0.0, -half]], [[0.6, 0.05], [0.6, 0.05]], [[10, 10]] * 2, [0.0, 0.0])
    inflated = walls.inflated(ROBOT.inflation)
    pose = np.array([x, 1e-15, 1e-13])
    assert pseudo_distance(body_points(pose, ROBOT.circle_offsets), inflated).min() < 0
    res = make_filter().filter(pose, [-0.1, -0.1], [0.0, 0.0], inflated, v_min=-0.1)
    assert res.status in ("passed", "modified")
    assert wheels_to_twist(res.u, ROBOT.half_track)[0] == pytest.approx(-0.1, abs=1e-3)


@pytest.mark.parametrize("max_iter", [None, 200])
def test_a_robot_wedged_among_margins_gets_standing_still_not_a_solver_failure(max_iter: int | None) -> None:
    # nosed into a slot, every circle inside a margin: forwards, turning and (v_min 0) backing
    # all go deeper, so the only feasible command is standing, where the constraints meet; ADMM
    # needs ~1000 iterations for that vertex, and running out of them would read as a failure
    front = float(np.max(ROBOT.circle_offsets))
    face = ROBOT.inflation - 0.02
    walls = ObstacleSet.superquadrics([[front + face + 0.05, 0.0], [0.0, face + 0.05], [0.0, -(face + 0.05)]],
                                      [[0.05, face + 0.1], [0.6, 0.05], [0.6, 0.05]], [[10, 10]] * 3, [0.0, 0.0, 0.0])
    sf = make_filter() if max_iter is None else make_filter(max_iter=max_iter)
    statuses = {sf.filter([0.0, 0.0, 0.0], u, [0.0, 0.0], walls.inflated(ROBOT.inflation)).status
                for u in ([0.1, 0.1], [0.05, 0.12], [0.12, 0.02], [-0.05, 0.05])}
    if max_iter is None:
        assert statuses == {"modified"}
    else:  # the old default: the control, so that this test can fail
        assert "braking" in statuses
