import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robotd.description import RobotParams
from robotd.planning.dynamic_window import dynamic_window, evaluate_rollouts, sample_window, within_wheel_limits
from robotd.planning.local_planner import evasion
from robotd.planning.obstacles import ObstacleSet
from robotd.planning.params import DWAParams

ROBOT = RobotParams()
DWA = DWAParams()


def test_window_is_vs_cap_vd():
    # v_c = 0.3, ω_c = 0.2, Δt = 0.1: Vd = [0.3 - 0.1, 0.3 + 0.1] x [0.2 - 0.3, 0.2 + 0.3]
    w = dynamic_window(0.3, 0.2, ROBOT, 0.1)
    assert (w.v_lo, w.v_hi) == pytest.approx((0.2, 0.4))
    assert (w.w_lo, w.w_hi) == pytest.approx((-0.1, 0.5))
    # at top speed Vs caps the window: v <= 0.5; at rest v >= v_min = 0
    assert dynamic_window(0.48, 0.0, ROBOT, 0.1).v_hi == pytest.approx(0.5)
    assert dynamic_window(0.0, 0.0, ROBOT, 0.1).v_lo == pytest.approx(0.0)
    assert dynamic_window(0.0, 1.4, ROBOT, 0.1).w_hi == pytest.approx(1.5)


def test_samples_on_the_paper_grid():
    w = dynamic_window(0.3, 0.0, ROBOT, 0.1)
    c = sample_window(w, ROBOT, DWA, 0.3, 0.0)
    vs = np.unique(np.round(c[:, 0], 9))
    assert vs == pytest.approx([0.2, 0.3, 0.4])
    ws = np.unique(np.round(c[:, 1], 9))
    assert np.diff(ws) == pytest.approx(np.full(len(ws) - 1, 0.05))


@settings(max_examples=200, deadline=None)
@given(st.floats(-0.2, 0.7), st.floats(-2.0, 2.0), st.floats(0.02, 0.5))
def test_every_sample_respects_the_window(v_c, w_c, dt):
    w = dynamic_window(v_c, w_c, ROBOT, dt)
    c = sample_window(w, ROBOT, DWA, v_c, w_c)
    assert np.all(w.contains(c[:, 0], c[:, 1]))
    assert np.all(c[:, 0] >= ROBOT.v_min - 1e-9) and np.all(c[:, 0] <= ROBOT.v_max + 1e-9)
    assert np.all(np.abs(c[:, 1]) <= ROBOT.omega_max + 1e-9)
    assert np.all(within_wheel_limits(c[:, 0], c[:, 1], ROBOT))


@pytest.mark.parametrize("gap, admissible", [(0.12, False), (0.30, True)])
def test_va_needs_room_to_stop(gap, admissible):
    """At 0.5 m/s: one window at speed (0.05 m) then v²/(2 v̇_b) = 0.125 m of braking."""
    r = 0.3
    inflated = r + ROBOT.inflation
    front = ROBOT.circle_offsets[-1]
    x = front + gap + inflated
    obs = ObstacleSet.circles([[x, 0.0]], r).inflated(ROBOT.inflation)
    dwa = DWAParams(horizon=4.0, rollout_dt=0.02)
    ev = evaluate_rollouts([0.0, 0.0, 0.0], np.array([[0.5, 0.0], [0.0, 1.0]]), obs, ROBOT, dwa)
    assert np.isfinite(ev.t_collision[0])  # holding 0.5 m/s hits it
    assert ev.admissible[0] == admissible
    assert ev.admissible[1]  # turning in place stays clear


def test_stopping_in_the_path_of_a_moving_obstacle_is_not_admissible():
    # an obstacle 2.5 m to the left coming at 0.5 m/s: braking in place gets hit, holding 0.5 m/s
    # forward clears its lane in time
    obs = ObstacleSet.circles([[0.0, 2.5]], 0.3, velocity=[[0.0, -0.5]]).inflated(ROBOT.inflation)
    ev = evaluate_rollouts([0.0, 0.0, 0.0], np.array([[0.0, 0.0], [0.5, 0.0]]), obs, ROBOT, DWAParams(horizon=6.0))
    assert not ev.admissible[0]
    assert ev.admissible[1] and ev.t_collision[1] == np.inf


def test_collision_time_and_clearance():
    obs = ObstacleSet.circles([[3.0, 0.0]], 0.5).inflated(ROBOT.inflation)
    ev = evaluate_rollouts([0.0, 0.0, 0.0], np.array([[0.5, 0.0]]), obs, ROBOT, DWAParams(horizon=6.0, rollout_dt=0.1))
    # front circle centre at x = 0.25 + 0.5 t touches R = 0.5 + inflation when 3 - (0.25 + 0.5 t) = R
    r = 0.5 + ROBOT.inflation
    t_touch = (3.0 - 0.25 - r) / 0.5
    assert ev.t_collision[0] == pytest.approx(np.ceil(t_touch / 0.1 - 1e-9) * 0.1, abs=1e-9)
    assert 0 < ev.clearance[0] < 0.2


def test_inside_the_margin_only_deeper_counts():
    obs = ObstacleSet.circles([[1.0, 0.0]], 0.5).inflated(ROBOT.inflation)
    # the front circle is already inside the inflated circle: backing away is not a collision
    ev = evaluate_rollouts([0.0, 0.0, np.pi], np.array([[0.3, 0.0], [0.0, 0.0]]), obs, ROBOT, DWA)
    assert ev.h0 < 0
    assert ev.t_collision[0] == np.inf
    assert ev.admissible.all()


def test_braking_must_stay_clear_after_the_horizon_too():
    # a crossing obstacle 6 m to the left coming at 0.5 m/s arrives after a 3 s horizon: stopping
    # here is not admissible although the 3 s rollouts are clear; with a short stop horizon it is
    obs = ObstacleSet.circles([[0.0, 6.0]], 0.3, velocity=[[0.0, -0.5]]).inflated(ROBOT.inflation)
    held_hits = np.array([[0.0, 0.0]])
    long = DWAParams(horizon=3.0, stop_horizon=14.0)
    ev = evaluate_rollouts([0.0, 0.0, 0.0], held_hits, obs, ROBOT, long)
    assert ev.t_collision[0] == np.inf  # within 3 s nothing happens, so holding still is fine
    # a candidate that collides within the horizon is judged by its braking manoeuvre
    wall = ObstacleSet.circles([[1.5, 0.0]], 0.3).inflated(ROBOT.inflation)
    both = ObstacleSet.concat([obs, wall])
    fast = np.array([[0.3, 0.0]])
    assert not evaluate_rollouts([0.0, 0.0, 0.0], fast, both, ROBOT, long).admissible[0]
    assert evaluate_rollouts([0.0, 0.0, 0.0], fast, both, ROBOT, DWAParams(horizon=3.0, stop_horizon=3.0)).admissible[0]


def test_an_inadmissible_candidate_escapes_until_its_braking_or_the_stopped_robot_is_hit():
    # the candidate of the test above, with the wall: held it hits the wall within the horizon;
    # braked it stops short of the wall, and the crosser reaches the stopped robot after the horizon
    obs = ObstacleSet.circles([[0.0, 6.0]], 0.3, velocity=[[0.0, -0.5]]).inflated(ROBOT.inflation)
    wall = ObstacleSet.circles([[1.5, 0.0]], 0.3).inflated(ROBOT.inflation)
    ev = evaluate_rollouts([0.0, 0.0, 0.0], np.array([[0.3, 0.0]]), ObstacleSet.concat([obs, wall]), ROBOT,
                           DWAParams(horizon=3.0, stop_horizon=14.0))
    assert not ev.admissible[0]
    assert ev.t_collision[0] < 3.0
    # the crosser's edge (inflated) reaches the stopped robot's circles at about (6 - R) / 0.5 s
    assert 3.0 <= ev.t_escape[0] <= (6.0 - 0.3 - ROBOT.inflation) / 0.5 + 0.5


def test_with_nothing_admissible_the_robot_brakes_straight_rather_than_turn_into_a_crosser():
    # a crosser (r 0.53 m) coming up at 0.35 m/s just ahead and to the right of a robot at 0.34 m/s
    # (crossing_side, seed 4, at 8.4 s): every candidate collides; the held rollout of a left turn
    # puts the collision off longest, but braking after any candidate puts it off longer, and
    # braking straight swings no corner into the crosser
    obs = ObstacleSet.circles([[1.1, -1.06]], 0.533, velocity=[[0.0, 0.35]]).inflated(ROBOT.inflation)
    window = dynamic_window(0.34, 0.0, ROBOT, DWA.window_time)
    grid = sample_window(window, ROBOT, DWA, 0.34, 0.0)
    ev = evaluate_rollouts([0.0, 0.0, 0.0], grid, obs, ROBOT, DWA)
    assert not ev.admissible.any()
    by_held = int(np.argmax(ev.t_collision))
    assert grid[by_held, 1] > 0.1  # the old rule's choice: a left turn
    chosen = grid[evasion(ev)]
    assert chosen == pytest.approx([window.v_lo, 0.0])
    assert ev.t_escape[evasion(ev)] > ev.t_collision[by_held]
