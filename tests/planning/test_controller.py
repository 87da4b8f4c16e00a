import math
import time

import numpy as np
import pytest

from robotd.planning.controller import Controller
from robotd.planning.kinematics import body_points, integrate_arc, wheels_to_twist
from robotd.planning.obstacles import ObstacleSet, min_pseudo_distance
from robotd.planning.params import ControllerParams
from robotd.planning.plan_runner import ProcessRunner, ThreadRunner
from robotd.planning.types import Goal, Observation

from .approach import arrive

TWO_CIRCLES = ObstacleSet.circles([[4.0, 2.2], [7.0, 3.8]], [0.6, 0.5])


def drive(ctl, start, goal, obstacles, seconds=60.0, tau=0.05):
    """A minimal plant: first-order wheels, exact arcs at 100 Hz, the controller at 10 Hz."""
    pose, u, t = np.array(start, dtype=float), np.zeros(2), 0.0
    h_min, statuses = math.inf, []
    body = obstacles.inflated(ctl.params.robot.circle_radius)
    while t < seconds:
        cmd = ctl.step(Observation(t, pose.copy(), u.copy(), obstacles, goal))
        statuses.append(cmd.status)
        if cmd.status in ("goal_reached", "unreachable"):
            break
        for _ in range(10):
            u = u + (cmd.wheel_speeds - u) * (0.01 / tau)
            v, w = wheels_to_twist(u, ctl.params.robot.half_track)
            pose = integrate_arc(pose, v, w, 0.01)
            if len(obstacles):
                h_min = min(h_min, float(min_pseudo_distance(body_points(pose, ctl.params.robot.circle_offsets), body).min()))
        t += 0.1
    return pose, statuses, h_min, t


@pytest.mark.parametrize("planner", ["dwa-impa", "dwa-mpa", "classic-dwa"])
def test_reaches_the_goal_without_touching(planner):
    ctl = Controller(ControllerParams(planner=planner, workspace=(0, 0, 12, 6)))
    pose, statuses, h_min, t = drive(ctl, [1.0, 3.0, 0.0], Goal(11.0, 3.0), TWO_CIRCLES)
    assert statuses[-1] == "goal_reached", statuses[-5:]
    assert np.hypot(pose[0] - 11, pose[1] - 3) <= 0.3 + 0.05
    assert h_min > 0  # the body circles never touched the true circles
    assert t < 45


def test_idle_without_a_goal_and_brakes_from_motion():
    ctl = Controller()
    cmd = ctl.step(Observation(0.0, np.zeros(3), np.zeros(2), ObstacleSet.empty(), None))
    assert cmd.status == "idle" and cmd.wheel_speeds == pytest.approx([0, 0])
    ctl.u_prev = np.array([0.4, 0.4])
    cmd = ctl.step(Observation(0.1, np.zeros(3), np.array([0.4, 0.4]), ObstacleSet.empty(), None))
    assert 0 < cmd.wheel_speeds[0] < 0.4  # decelerating at the limit, not a jump to zero


@pytest.mark.parametrize("field", ["pose", "wheel speeds", "time", "obstacles"])
def test_non_finite_input_brakes_and_names_it(field):
    pose, wheels, t, obs = np.zeros(3), np.zeros(2), 0.0, ObstacleSet.empty()
    if field == "pose":
        pose = np.array([0.0, np.nan, 0.0])
    elif field == "wheel speeds":
        wheels = np.array([np.inf, 0.0])
    elif field == "time":
        t = math.nan
    else:
        obs = ObstacleSet.circles([[np.nan, 1.0]], 0.5)
    cmd = Controller().step(Observation(t, pose, wheels, obs, Goal(5.0, 5.0)))
    assert cmd.status == "braking"
    assert cmd.diagnostics.reason == f"non-finite input: {field}"
    assert np.all(np.isfinite(cmd.wheel_speeds))


def test_goal_inside_an_obstacle_is_unreachable_once_it_stays_blocked():
    ctl = Controller()
    gp = ctl.params.global_planner
    obstacle = ObstacleSet.circles([[10, 10]], 1.0)
    t, cmd = 0.0, None
    while t < gp.unreachable_after + 2.0:
        cmd = ctl.step(Observation(t, np.array([1.0, 1.0, 0.0]), np.zeros(2), obstacle, Goal(10.0, 10.2)))
        if cmd.status == "unreachable":
            break
        t += 0.1
    assert cmd.status == "unreachable" and "goal inside" in cmd.diagnostics.reason
    assert cmd.wheel_speeds == pytest.approx([0, 0])


def test_a_sealed_goal_is_unreachable_at_once_and_reopens_when_a_wall_goes():
    walls = [[[8.0, 10.0], [3.0, 0.2]], [[8.0, 6.0], [3.0, 0.2]], [[5.0, 8.0], [0.2, 2.2]], [[11.0, 8.0], [0.2, 2.2]]]
    ring = ObstacleSet.superquadrics([w[0] for w in walls], [w[1] for w in walls], [[10, 10]] * 4)
    ctl = Controller(ControllerParams(workspace=(0, 0, 16, 16)))
    pose = np.array([1.0, 1.0, 0.0])
    cmd = ctl.step(Observation(0.0, pose, np.zeros(2), ring, Goal(8.0, 8.0)))
    assert cmd.status == "unreachable" and "no route" in cmd.diagnostics.reason
    opened = ring.subset([0, 1, 2])  # the east wall moved away: the route re-opens
    for k in range(1, 5):
        cmd = ctl.step(Observation(0.1 * k, pose, np.zeros(2), opened, Goal(8.0, 8.0)))
    assert cmd.status == "navigating" and len(ctl.global_path) > 2


def test_a_false_obstacle_on_the_goal_that_goes_away_is_not_fatal():
    ctl = Controller(ControllerParams(workspace=(0, 0, 12, 6)))
    ghost = ObstacleSet.circles([[11.0, 3.0]], 0.3)
    pose = np.array([1.0, 3.0, 0.0])
    for k in range(20):  # 2 s of a detection sitting on the goal: retried, not given up
        cmd = ctl.step(Observation(0.1 * k, pose, np.zeros(2), ghost, Goal(11.0, 3.0)))
    assert cmd.status != "unreachable" and ctl.failures >= 1
    assert cmd.wheel_speeds == pytest.approx([0, 0])
    for k in range(20, 40):  # the detection went away: the goal is reachable
        cmd = ctl.step(Observation(0.1 * k, pose, np.zeros(2), ObstacleSet.empty(), Goal(11.0, 3.0)))
    assert cmd.status == "navigating" and ctl.failures == 0 and len(ctl.global_path) > 2


def test_final_yaw_is_reached():
    ctl = Controller(ControllerParams(workspace=(0, 0, 10, 10)))
    pose, statuses, _, _ = drive(ctl, [2.0, 2.0, 0.0], Goal(5.0, 2.0, yaw=math.pi / 2), ObstacleSet.empty(), seconds=40)
    assert statuses[-1] == "goal_reached"
    assert abs((pose[2] - math.pi / 2 + math.pi) % (2 * math.pi) - math.pi) < 0.15


@pytest.mark.parametrize("make_runner", [ThreadRunner, ProcessRunner], ids=["thread", "process"])
def test_a_worker_runner_keeps_the_step_from_waiting(make_runner) -> None:
    runner = make_runner()
    try:
        ctl = Controller(ControllerParams(workspace=(0, 0, 12, 6)), runner=runner)
        obs = Observation(0.0, np.array([1.0, 3.0, 0.0]), np.zeros(2), TWO_CIRCLES, Goal(11.0, 3.0))
        first = ctl.step(obs)
        assert first.diagnostics.reason == "waiting for a global plan"
        assert first.wheel_speeds == pytest.approx([0, 0])
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not len(ctl.global_path):
            time.sleep(0.05)
            cmd = ctl.step(obs)
        assert len(ctl.global_path) > 2 and cmd.status == "navigating" and cmd.diagnostics.replanned
    finally:
        runner.close()


def test_the_process_runner_survives_a_dead_worker_and_close_stops_it() -> None:
    runner = ProcessRunner()
    try:
        ctl = Controller(ControllerParams(workspace=(0, 0, 12, 6)), runner=runner)
        obs = Observation(0.0, np.array([1.0, 3.0, 0.0]), np.zeros(2), TWO_CIRCLES, Goal(11.0, 3.0))
        ctl.step(obs)
        for process in list(runner._pool._processes.values()):  # the worker dies mid-plan
            process.kill()
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not ctl.failures:
            time.sleep(0.05)
            ctl.step(obs)
        assert ctl.failures, "a dead worker must count as a failed plan"
        while time.monotonic() < deadline and not len(ctl.global_path):  # the retry gets a new worker
            time.sleep(0.05)
            ctl.step(Observation(obs.t + 2.0, obs.pose, obs.wheel_speeds, obs.obstacles, obs.goal))
        assert len(ctl.global_path) > 2
        workers = list(runner._pool._processes.values())
    finally:
        runner.close()
    assert workers and not any(process.is_alive() for process in workers), workers


def test_diagnostics_serialise():
    ctl = Controller(ControllerParams(workspace=(0, 0, 12, 6)))
    cmd = ctl.step(Observation(0.0, np.array([1.0, 3.0, 0.0]), np.zeros(2), TWO_CIRCLES, Goal(11.0, 3.0)))
    d = cmd.diagnostics.to_dict()
    assert isinstance(d["global_path"], list) and len(d["global_path"]) > 2
    assert d["replanned"] is True and d["step_ms"] >= 0


def test_tracking_term_turns_back_towards_the_path():
    """Eq 14's x_d + K sat(μ e): left of the path -> turn right, saturating at the gain."""
    ctl = Controller(ControllerParams(workspace=(0, 0, 12, 6)))
    ctl.step(Observation(0.0, np.array([1.0, 3.0, 0.0]), np.zeros(2), ObstacleSet.empty(), Goal(11.0, 3.0)))
    k = ctl.params.local.track_gain
    width = ctl.params.local.track_saturation
    on = ctl._track(np.array([3.0, 3.0, 0.0]), 0.4, 0.0, 0.0)
    left = ctl._track(np.array([3.0, 3.0 + 0.5 * width, 0.0]), 0.4, 0.0, 0.0)
    right = ctl._track(np.array([3.0, 3.0 - 1.5 * width, 0.0]), 0.4, 0.0, 0.0)
    assert on == pytest.approx(0.0, abs=1e-3)
    assert left == pytest.approx(-0.5 * k, abs=1e-2)
    dw = ctl.params.robot.alpha_max * ctl.params.dwa.window_time
    assert right == pytest.approx(min(k, dw), abs=1e-2)  # saturated, and inside the window
    assert ctl._track(np.array([3.0, 3.0 + 3 * width, 0.0]), 0.4, 0.1, 0.0) == 0.1  # far off: the planner's call


def test_a_standing_robot_at_a_bend_turns_onto_the_path_instead_of_waiting():
    """The spiral's first corner: standing at the tip of a wall, facing it, the path bending round
    the tip. No move of the standing robot's window follows the bend as closely as standing on the
    path does, so the planner's best is to stand; the controller turns towards the path instead."""
    from robotd.planning.global_planner import GlobalPlan

    walls = ObstacleSet.superquadrics([[3.0, 15.0], [15.0, -1.0]], [[0.15, 12.15], [30.0, 1.0]], [[10, 10], [10, 10]], [0.0, 0.0])
    path = np.array([[1.97, 1.66], [3.4, 2.13], [3.61, 2.29], [3.65, 2.89], [3.8, 8.0]])
    goal = Goal(3.8, 8.0)
    pose = np.array([2.372, 1.796, 0.823])
    ctl = Controller(ControllerParams())
    ctl._set_goal(goal)
    length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    assert ctl._adopt(GlobalPlan(path, path, length, True, length, 1.0), pose)
    ctl._last_request_t = 0.0  # the plan is fresh: no re-plan in this step
    cmd = ctl.step(Observation(0.1, pose, np.zeros(2), walls, goal))
    assert cmd.diagnostics.reason == "turning onto the path"
    assert cmd.omega < -0.05  # towards the path's heading (about 0.3 rad, the robot faces 0.82)


def test_a_turn_in_place_the_safety_filter_would_stop_goes_the_long_way_round():
    """A standing robot whose rear circle is already inside the margin of something on its right:
    turning left (the short way to the path) swings that circle deeper, which the safety filter
    refuses; the turn goes right, the long way round, instead of being held at zero."""
    from robotd.planning.types import Diagnostics

    ctl = Controller(ControllerParams())
    robot = ctl.params.robot
    rear = float(np.min(robot.circle_offsets))
    r = 0.1
    reach = r + robot.inflation
    obstacle = ObstacleSet.circles([[rear, -0.9 * reach]], r)  # rear circle 10 % inside the margin
    pose = np.array([0.0, 0.0, 0.0])
    diag = Diagnostics()
    assert ctl._start_turn(pose, 0.0, obstacle, diag, 0.8)
    _, w = wheels_to_twist(diag.extra["_turn"], robot.half_track)
    assert w < 0.0  # clockwise: the rear circle moves up, out of the margin
    free = Diagnostics()
    assert ctl._start_turn(pose, 0.0, ObstacleSet.empty(), free, 0.8)
    assert wheels_to_twist(free.extra["_turn"], robot.half_track)[1] > 0.0  # nothing in the way: the short way


class _HeldRunner:
    """Takes every request and never returns a plan (a worker still busy with the re-plan)."""

    busy = False

    def submit(self, planner, request) -> bool:
        return True

    def poll(self):
        return None

    def close(self) -> None:
        pass


@pytest.mark.parametrize(("ahead", "slows"), [(1.2, True), (6.0, False)])
def test_a_path_blocked_within_reach_slows_the_robot_while_the_re_plan_is_out(ahead: float, slows: bool) -> None:
    # driving along an open field's straight path at 0.5 m/s with plans inline; then the planner
    # answers no more and a disc lands on the path `ahead` [m] of the robot: within the stretch the
    # rollouts cover the robot brakes at once, farther on it drives on until the re-plan comes
    ctl = Controller(ControllerParams(workspace=(0, 0, 20, 6)))
    goal = Goal(19.0, 3.0)
    pose, u, t = np.array([1.0, 3.0, 0.0]), np.zeros(2), 0.0
    none = ObstacleSet.circles(np.zeros((0, 2)), np.zeros(0))
    while t < 6.0:  # reach full speed on the planned path
        cmd = ctl.step(Observation(t, pose.copy(), u.copy(), none, goal))
        u = cmd.wheel_speeds
        pose = integrate_arc(pose, *wheels_to_twist(u, ctl.params.robot.half_track), 0.1)
        t += 0.1
    v_c = float(wheels_to_twist(u, ctl.params.robot.half_track)[0])
    assert v_c > 0.45
    ctl.runner = _HeldRunner()
    disc = ObstacleSet.circles([[pose[0] + ctl.params.robot.length / 2 + ahead + 0.3, pose[1]]], 0.3)
    cmd = ctl.step(Observation(t, pose.copy(), u.copy(), disc, goal))
    v = float(wheels_to_twist(cmd.wheel_speeds, ctl.params.robot.half_track)[0])
    assert (cmd.diagnostics.reason == "path blocked ahead: slowing until the re-plan") == slows
    assert (v < v_c - 0.05) == slows


@pytest.mark.parametrize("back_out_time", [1.0, 0.0])
def test_a_robot_nosed_into_a_slot_inside_its_margins_backs_out_instead_of_standing(back_out_time: float) -> None:
    """The robot stands nosed into a slot, its circles 2 cm inside the margins of the walls ahead
    and on both sides, the goal behind it: going on, and turning either way, would go deeper
    (which the planner and the safety filter refuse), so without backing up it stands for good."""
    params = ControllerParams(workspace=(-6, -3, 3, 3))
    params = params.model_copy(update={"local": params.local.model_copy(update={"back_out_time": back_out_time})})
    ctl = Controller(params)
    robot = params.robot
    front, into, t = float(np.max(robot.circle_offsets)), 0.02, 0.05
    face = robot.inflation - into  # circle centre to wall face
    walls = ObstacleSet.superquadrics(
        [[front + face + t, 0.0], [0.0, face + t], [0.0, -(face + t)]],
        [[t, face + 2 * t], [0.6, t], [0.6, t]], [[10, 10]] * 3, [0.0, 0.0, 0.0])
    start = np.array([0.0, 0.0, 0.0])
    assert float(min_pseudo_distance(body_points(start, robot.circle_offsets), walls.inflated(robot.inflation)).min()) < 0
    arrive(ctl, start, 0.0)
    pose, _statuses, h_min, _ = drive(ctl, start, Goal(-4.0, 0.0), walls, seconds=20.0)
    assert h_min > 0.0  # never touched a wall
    if back_out_time > 0:
        assert pose[0] < -0.5  # out of the slot, on the way to the goal
    else:  # the control: standing for good
        assert abs(pose[0]) < 0.05 and abs(pose[1]) < 0.05


@pytest.mark.parametrize(("progress_time", "came_from"), [(5.0, "behind"), (0.0, "behind"), (5.0, "nowhere")])
def test_a_robot_wedged_just_outside_its_margins_backs_out_the_way_it_came_when_it_makes_no_progress(
    progress_time: float, came_from: str
) -> None:
    """The slot of the test above, its walls 2 cm beyond the margins: the robot is inside none, so
    the stall back-out does not apply, yet going on and turning either way enter a margin. Without
    the progress checker (progress_time 0, the control) it stands for good. It backs out only
    along the way it came (its trail): placed there with no trail, backing up would drive the rear
    where nothing was seen, so it stands."""
    params = ControllerParams(workspace=(-6, -3, 3, 3))
    params = params.model_copy(update={"local": params.local.model_copy(update={"progress_time": progress_time})})
    ctl = Controller(params)
    robot = params.robot
    front, gap, t = float(np.max(robot.circle_offsets)), 0.02, 0.05
    face = robot.inflation + gap  # circle centre to wall face
    walls = ObstacleSet.superquadrics(
        [[front + face + t, 0.0], [0.0, face + t], [0.0, -(face + t)]],
        [[t, face + 2 * t], [0.6, t], [0.6, t]], [[10, 10]] * 3, [0.0, 0.0, 0.0])
    start = np.array([0.0, 0.0, 0.0])
    assert float(min_pseudo_distance(body_points(start, robot.circle_offsets), walls.inflated(robot.inflation)).min()) > 0
    if came_from == "behind":
        arrive(ctl, start, 0.0)
    pose, _statuses, h_min, _ = drive(ctl, start, Goal(-4.0, 0.0), walls, seconds=30.0)
    assert h_min > 0.0
    if progress_time > 0 and came_from == "behind":
        assert pose[0] < -0.3  # backing out of the slot
    else:
        assert abs(pose[0]) < 0.05 and abs(pose[1]) < 0.05
