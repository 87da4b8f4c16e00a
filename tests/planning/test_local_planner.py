"""The local planner's MPA refinement: it must find what the grid cannot, and cost only its iterations."""

import numpy as np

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
