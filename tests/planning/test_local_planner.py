"""The local planner's MPA refinement: it must find what the grid cannot, and cost only its iterations."""

import numpy as np
import pytest

from robotd.planning import path as pathlib
from robotd.planning.dynamic_window import dynamic_window, evaluate_rollouts, sample_window
from robotd.planning.local_planner import LocalPlanner, PathTarget
from robotd.planning.mpa import minimize
from robotd.planning.obstacles import ObstacleSet
from robotd.planning.params import ClassicDWAParams, DWAParams, LocalPlannerParams, RobotParams


def _planner(refine: bool, receding: bool = True) -> LocalPlanner:
    params = LocalPlannerParams(refine=refine, receding=receding)
    return LocalPlanner("dwa-impa", RobotParams(), DWAParams(), params, ClassicDWAParams())


def _target() -> PathTarget:
    line = np.stack([np.linspace(-0.5, 6.0, 66), np.full(66, 0.03)], axis=1)
    s = pathlib.arc_length(line) - 0.5
    return PathTarget(line, s, 0.0, np.array([20.0, 0.0]), 20.0, pathlib.PathIndex.build(line, s))


def test_the_refinement_beats_the_best_grid_command():
    """Off-grid previous command (smoothness term) and an off-grid path offset: the continuous
    optimum lies between grid points. Bypassing the refinement leaves the grid's score."""
    pose = np.array([0.0, 0.0, 0.0])
    prev = (0.337, 0.031)
    obstacles = ObstacleSet.circles([[3.0, 1.6]], [0.3])
    lp, rng = _planner(True), np.random.default_rng(1)
    for _ in range(8):  # receding: one MPA iteration per control cycle, the population carried over
        refined = lp.plan(pose, 0.337, 0.031, obstacles, _target(), prev, rng)
    grid = _planner(False).plan(pose, 0.337, 0.031, obstacles, _target(), prev, np.random.default_rng(1))
    assert refined.refined and not grid.refined
    assert refined.score > grid.score + 1e-4
    # the refined command is inside the window and off the grid
    robot, dwa = RobotParams(), DWAParams()
    window = dynamic_window(0.337, 0.031, robot, dwa.window_time)
    assert window.contains(refined.v, refined.omega)
    cands = sample_window(window, robot, dwa, 0.337, 0.031)
    assert np.min(np.abs(cands - [refined.v, refined.omega]).sum(axis=1)) > 1e-6


def test_the_refined_command_is_admissible_and_its_trajectory_is_its_own():
    pose = np.array([0.0, 0.0, 0.0])
    obstacles = ObstacleSet.circles([[2.0, 0.5]], [0.4])
    lp, rng = _planner(True), np.random.default_rng(2)
    for _ in range(6):
        res = lp.plan(pose, 0.4, 0.0, obstacles, _target(), (0.4, 0.0), rng)
    ev = evaluate_rollouts(pose, np.array([[res.v, res.omega]]), lp._local_obstacles(pose, obstacles), lp.robot, lp.dwa)
    assert ev.admissible[0]
    np.testing.assert_allclose(res.trajectory, ev.poses[0])


def test_the_per_step_refinement_beats_the_best_grid_command_too():
    pose, prev = np.array([0.0, 0.0, 0.0]), (0.337, 0.031)
    params = LocalPlannerParams(refine=True, receding=False)
    lp = LocalPlanner("dwa-impa", RobotParams(), DWAParams(), params, ClassicDWAParams())
    refined = lp.plan(pose, 0.337, 0.031, ObstacleSet.empty(), _target(), prev, np.random.default_rng(1))
    grid = _planner(False).plan(pose, 0.337, 0.031, ObstacleSet.empty(), _target(), prev, np.random.default_rng(1))
    assert refined.refined and refined.score > grid.score + 1e-4


def test_lean_mpa_costs_one_population_evaluation_per_iteration_with_a_known_start():
    calls = []

    def f(x):
        calls.append(len(x))
        return (x**2).sum(axis=1)

    rng = np.random.default_rng(0)
    init = rng.uniform(-1, 1, (8, 2))
    res = minimize(f, -np.ones(2), np.ones(2), population=8, iterations=5, rng=rng, initial=init,
                   initial_fitness=(init**2).sum(axis=1), lean=True)
    assert calls == [8] * 5
    assert res.evaluations == 40
    assert res.best_f <= float((init**2).sum(axis=1).min())


def test_lean_mpa_still_converges():
    res = minimize(lambda x: (x**2).sum(axis=1), -10 * np.ones(5), 10 * np.ones(5), population=20, iterations=200,
                   lean=True, rng=np.random.default_rng(0))
    assert res.best_f < 1e-6


def test_the_critics_sum_to_the_papers_objective_and_explain_the_choice():
    import math

    from robotd.planning.kinematics import wrap_angle

    lp, target = _planner(False), _target()
    robot, dwa = lp.robot, lp.dwa
    pose, prev = np.array([0.0, 0.1, 0.05]), (0.3, 0.02)
    window = dynamic_window(0.3, 0.02, robot, dwa.window_time)
    cands = sample_window(window, robot, dwa, 0.3, 0.02)
    obstacles = ObstacleSet.circles([[2.5, 0.4]], 0.3).inflated(robot.inflation)
    ev = evaluate_rollouts(pose, cands, obstacles, robot, dwa)
    got = lp._score_paper(ev, target, prev, window)
    # the objective written out as one expression (its form before the critics)
    proj = pathlib.project(ev.poses[..., :2], target.path, target.s)
    decay = np.exp(-ev.times / 0.8)
    v, w = cands[:, 0], cands[:, 1]
    clear = np.clip(ev.clearance, 0, dwa.clearance_cap) / dwa.clearance_cap
    clear = np.where(np.isfinite(ev.t_collision), -(1 - ev.t_collision / dwa.horizon), clear)
    v_des = min(robot.v_max, math.sqrt(2 * 0.5 * robot.decel_max * target.goal_distance))
    want = (
        -dwa.w_path * (proj.distance * decay).sum(axis=1) / decay.sum() / 0.5
        + dwa.w_progress * (proj.s[:, -1] - target.s_robot) / (robot.v_max * dwa.horizon)
        - dwa.w_heading * np.abs(wrap_angle(ev.poses[:, -1, 2] - proj.heading[:, -1])) / math.pi
        + dwa.w_clearance * clear
        + dwa.w_speed * (1 - np.abs(v - v_des) / robot.v_max)
        - dwa.w_smooth * (np.abs(v - prev[0]) / robot.v_max + np.abs(w - prev[1]) / robot.omega_max)
    )
    want = np.where(ev.admissible, want, -np.inf)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    chosen = lp.plan(pose, 0.3, 0.02, ObstacleSet.circles([[2.5, 0.4]], 0.3), target, prev, np.random.default_rng(0))
    assert set(chosen.critics) == {"path_distance", "progress", "heading", "clearance", "speed", "smoothness"}
    assert sum(chosen.critics.values()) == pytest.approx(chosen.score)
