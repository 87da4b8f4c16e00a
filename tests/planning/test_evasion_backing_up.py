"""An evasion may back up: a robot standing in a crosser's lane gets out of its way (issue 9 item 4)."""

import math

import numpy as np
import pytest

from robotd.planning.controller import Controller
from robotd.planning.dynamic_window import dynamic_window
from robotd.planning.kinematics import body_points, integrate_arc, wheels_to_twist
from robotd.planning.local_planner import reverse_candidates
from robotd.planning.obstacles import ObstacleSet, min_pseudo_distance
from robotd.planning.params import ControllerParams, DWAParams, LocalPlannerParams
from robotd.planning.types import Goal, Observation

CROSSER_R = 0.8  # [m] moving_crossing's second crosser, coming down at 0.25 m/s
CROSSER_V = np.array([0.0, -0.25])


def params(reverse: float) -> ControllerParams:
    return ControllerParams(workspace=(-5, -5, 10, 10), local=LocalPlannerParams(evade_reverse_speed=reverse))


def crossing(c0: np.ndarray, t: float) -> ObstacleSet:
    return ObstacleSet.circles([c0 + CROSSER_V * t], CROSSER_R, velocity=[CROSSER_V])


def drive_past_a_crosser(ctl: Controller, c0: np.ndarray, seconds: float = 12.0, tau: float = 0.05):
    """The robot starts at rest at the origin facing +x, the goal 6 m ahead; a crosser whose lane
    holds the robot's nose comes down on it. The controller is told the crosser's true position
    and velocity every 0.1 s. Returns (min H of the body circles to the true crosser, whether the
    robot ever drove backwards)."""
    pose, u, t = np.zeros(3), np.zeros(2), 0.0
    h_min, backed = math.inf, False
    r = ctl.params.robot
    while t < seconds:
        cmd = ctl.step(Observation(t, pose.copy(), u.copy(), crossing(c0, t), Goal(6.0, 0.0)))
        for k in range(10):
            u = u + (cmd.wheel_speeds - u) * (0.01 / tau)
            v, w = wheels_to_twist(u, r.half_track)
            backed |= float(v) < -0.01
            pose = integrate_arc(pose, v, w, 0.01)
            body = crossing(c0, t + 0.01 * (k + 1)).inflated(r.circle_radius)
            h_min = min(h_min, float(min_pseudo_distance(body_points(pose, r.circle_offsets), body).min()))
        t += 0.1
    return h_min, backed


def test_reverse_candidates_exist_only_for_a_robot_slow_enough_to_back_up_within_one_window():
    robot, dwa = params(0.2).robot, DWAParams()
    at_rest = reverse_candidates(dynamic_window(0.0, 0.0, robot, dwa.window_time), 0.0, robot, dwa, 0.2)
    assert len(at_rest) and (at_rest[:, 0] < 0).all()
    assert at_rest[:, 0].min() == pytest.approx(-robot.decel_max * dwa.window_time)  # one window's reach
    assert len(reverse_candidates(dynamic_window(0.3, 0.0, robot, dwa.window_time), 0.3, robot, dwa, 0.2)) == 0
    assert len(reverse_candidates(dynamic_window(0.0, 0.0, robot, dwa.window_time), 0.0, robot, dwa, 0.0)) == 0
    # never faster backwards than the evasion's limit, however long the window
    slow = reverse_candidates(dynamic_window(0.0, 0.0, robot, 1.0), 0.0, robot, DWAParams(window_time=1.0), 0.2)
    assert slow[:, 0].min() == pytest.approx(-0.2)


@pytest.mark.slow
def test_a_robot_standing_in_a_crossers_lane_backs_out_of_its_way():
    # the crosser's lane x in [0.25, 1.85] holds the robot's nose (x 0.375); it arrives in about 2 s,
    # too soon to drive across in front of it
    c0 = np.array([1.05, 1.5])
    h_back, backed = drive_past_a_crosser(Controller(params(0.2)), c0)
    assert backed and h_back > 0.0
    # the control: an evasion that may not back up is hit standing, as moving_crossing seed 4 was
    h_stand, backed = drive_past_a_crosser(Controller(params(0.0)), c0)
    assert not backed and h_stand < 0.0
