import math

import numpy as np
import pytest

from robotd.planning.kinematics import body_points
from robotd.planning.local_planner import LocalPlanner
from robotd.planning.obstacles import ObstacleSet
from robotd.planning.params import ClassicDWAParams, DWAParams, LocalPlannerParams, RobotParams
from robotd.planning.trail import Trail


def _trail(points, yaw=0.0, offsets=(0.0,)) -> Trail:
    trail = Trail(offsets)
    for p in points:
        trail.add(np.array([p[0], p[1], yaw]))
    return trail


def test_the_trail_is_the_polyline_driven_and_distances_are_to_its_segments():
    trail = _trail([(x, 0.0) for x in np.arange(0.0, 1.0001, 0.01)] + [(1.0, y) for y in np.arange(0.01, 0.5001, 0.01)])
    line = trail.poses()[:, :2]
    assert np.allclose(line[0], (0.0, 0.0)) and np.allclose(line[-1], (1.0, 0.5))
    assert np.all(np.hypot(*np.diff(line[:-1], axis=0).T) >= trail.spacing - 1e-9)
    d = trail.distance(np.array([[0.5, 0.2], [1.3, 0.25], [-0.3, 0.0], [0.5, 0.0]]))
    assert d == pytest.approx([0.2, 0.3, 0.3, 0.0], abs=1e-9)


def test_a_pose_that_jumps_starts_the_trail_again_and_a_single_point_knows_no_way():
    trail = _trail([(0.0, 0.0), (0.1, 0.0), (0.2, 0.0)])
    assert trail.distance(np.array([0.1, 0.0])) == pytest.approx(0.0)
    trail.add(np.array([5.0, 0.0, 0.0]))  # relocalised: the segment across the jump was never driven
    assert np.isinf(trail.distance(np.array([2.5, 0.0])))
    trail.add(np.array([5.1, 0.0, 0.0]))
    assert trail.distance(np.array([5.05, 0.0])) == pytest.approx(0.0)
    assert trail.distance(np.array([0.1, 0.0])) == pytest.approx(4.9)


def test_the_trail_keeps_its_newest_poses():
    trail = Trail((0.0,), spacing=0.05, max_poses=20)
    xs = np.arange(0.0, 10.0, 0.06)
    for x in xs:
        trail.add(np.array([x, 0.0, 0.0]))
    assert trail.poses()[:, 0] == pytest.approx(xs[-20:])


def test_turning_in_place_sweeps_the_circles_paths():
    """A body with circles 0.3 m ahead of and behind its centre, turned in place by a quarter turn:
    the circles' arcs are on the trail, the space the body never covered is not."""
    trail = Trail((-0.3, 0.0, 0.3))
    for yaw in np.linspace(0.0, math.pi / 2, 40):
        trail.add(np.array([0.0, 0.0, yaw]))
    on_arc = 0.3 * np.array([math.cos(math.pi / 4), math.sin(math.pi / 4)])
    assert trail.distance(on_arc) < 0.005
    assert trail.distance(np.array([0.3, -0.3])) > 0.1


@pytest.mark.parametrize(("came_from", "backs"), [(math.pi, True), (-math.pi / 2, False), (None, True)])
def test_a_back_out_keeps_to_the_way_the_robot_came(came_from: float | None, backs: bool):
    """A robot facing +x with an obstacle ahead: it may back straight along its trail when it came
    from -x; arrived from -y (and turned in place), every backing command leaves the trail; with no
    trail given (the control) backing is allowed anywhere."""
    robot = RobotParams()
    local = LocalPlannerParams()
    planner = LocalPlanner("dwa-impa", robot, DWAParams(), local, ClassicDWAParams())
    ahead = ObstacleSet.superquadrics([[0.6, 0.0]], [[0.05, 0.5]], [[10, 10]], [0.0])
    trail = None
    if came_from is not None:
        trail = _trail([(s * math.cos(came_from), s * math.sin(came_from)) for s in np.arange(1.0, -1e-9, -0.05)],
                       came_from + math.pi, robot.circle_offsets)
        trail.add(np.zeros(3))  # turned in place to face +x
    back = planner.back_out(np.zeros(3), 0.0, 0.0, ahead, trail)
    assert (back is not None) == backs
    if back is not None:
        assert back.v < 0.0
        if trail is not None:
            soon = back.trajectory[: int(local.back_out_time / DWAParams().rollout_dt)]
            circles = body_points(soon, robot.circle_offsets)
            assert trail.distance(circles).max() <= local.back_out_trail_tolerance
