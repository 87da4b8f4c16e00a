import numpy as np
import pytest

from robotd.description import RobotParams
from robotd.planning.clearance_map import build_clearance_map
from robotd.planning.global_planner import GlobalPlanner
from robotd.planning.obstacles import ObstacleSet, min_pseudo_distance
from robotd.planning.params import GlobalPlannerParams, MPAParams

ROBOT = RobotParams()
BOUNDS = ((0.0, 0.0), (30.0, 30.0))
# a U-shaped trap opening towards the start at (2, 15); the straight line to (28, 15) runs into it
U_TRAP = ObstacleSet.superquadrics(
    center=[[15.0, 15.0], [12.5, 18.0], [12.5, 12.0]],
    semi_axes=[[0.3, 3.3], [2.5, 0.3], [2.5, 0.3]],
    exponents=[[4.0, 4.0]] * 3,
)


def planner(variant="improved", **kw):
    return GlobalPlanner(GlobalPlannerParams(mpa=MPAParams(variant=variant, population=50, iterations=60), **kw), ROBOT)


def test_clearance_map_matches_the_exact_pseudo_distance():
    obs = ObstacleSet.circles([[5.0, 5.0], [7.0, 4.0]], [1.0, 0.5]).inflated(0.3)
    cmap = build_clearance_map(obs, [0, 0], [10, 10], 0.05, cap=2.0)
    pts = np.random.default_rng(0).uniform(0.5, 9.5, (500, 2))
    exact = np.minimum(min_pseudo_distance(pts, obs), 2.0)
    assert cmap.lookup(pts) == pytest.approx(exact, abs=0.05)
    assert cmap.lookup(np.array([[-1.0, 5.0]])) == pytest.approx([-1.0])  # outside the map is a wall


@pytest.mark.parametrize("variant", ["original", "improved"])
def test_escapes_the_u_trap(variant):
    plan = planner(variant, time_budget=1e6).plan([2.0, 15.0], [28.0, 15.0], U_TRAP, BOUNDS, np.random.default_rng(0))
    assert plan.collision_free
    h = min_pseudo_distance(plan.path, U_TRAP.inflated(ROBOT.inflation))
    assert h.min() >= 0
    assert plan.path[0] == pytest.approx([2, 15]) and plan.path[-1] == pytest.approx([28, 15])
    # around the trap's arms (y in [11.7, 18.3]) costs at least the detour over an arm's end
    assert 27.0 < plan.length < 40.0
    extra = 0 if variant == "original" else 50 * 20  # eq 22's added evaluation, t = 0..19 of 60
    assert len(plan.history) == plan.iterations and plan.evaluations == 2 * 50 * plan.iterations + extra


def test_free_field_gives_a_straight_path():
    plan = planner().plan([1.0, 1.0], [20.0, 10.0], ObstacleSet.empty(), BOUNDS, np.random.default_rng(1))
    assert plan.collision_free
    assert plan.length == pytest.approx(np.hypot(19, 9), rel=0.02)


def test_goal_inside_an_obstacle_or_outside_the_workspace():
    obs = ObstacleSet.circles([[10.0, 10.0]], 1.0)
    plan = planner().plan([1.0, 1.0], [10.2, 10.0], obs, BOUNDS, np.random.default_rng(0))
    assert not plan.collision_free and plan.reason.startswith("goal inside")
    plan = planner().plan([1.0, 1.0], [29.9, 10.0], obs, BOUNDS, np.random.default_rng(0))
    assert not plan.collision_free and plan.reason.startswith("goal outside")


def test_enclosed_goal_finds_no_collision_free_path():
    ring = ObstacleSet.superquadrics(
        center=[[20.0, 22.0], [20.0, 18.0], [18.0, 20.0], [22.0, 20.0]],
        semi_axes=[[2.4, 0.3], [2.4, 0.3], [0.3, 2.4], [0.3, 2.4]],
        exponents=[[5.0, 5.0]] * 4,
    )
    plan = planner(time_budget=0.3).plan([2.0, 2.0], [20.0, 20.0], ring, BOUNDS, np.random.default_rng(0))
    assert not plan.collision_free and plan.min_pseudo_distance < 0


def test_warm_start_keeps_a_good_path():
    rng = np.random.default_rng(0)
    first = planner().plan([2.0, 15.0], [28.0, 15.0], U_TRAP, BOUNDS, rng)
    again = planner().plan([2.0, 15.0], [28.0, 15.0], U_TRAP, BOUNDS, np.random.default_rng(5), warm_start=first)
    assert again.collision_free and again.fitness <= first.fitness + 1e-9
