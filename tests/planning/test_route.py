"""The route layer: complete search on the lattice of free cells, and the cached blocked check."""

import numpy as np

from robotd.planning.clearance_map import build_clearance_map
from robotd.planning.global_planner import GlobalPlanner, PlanFailure
from robotd.planning.obstacles import ObstacleSet, min_pseudo_distance
from robotd.planning.params import GlobalPlannerParams, RobotParams
from robotd.planning.path_blocked import BlockedCheck
from robotd.planning.route import RouteStatus, find_route

ROBOT = RobotParams()


def _walls(boxes):
    return ObstacleSet.superquadrics([b[0] for b in boxes], [b[1] for b in boxes], [[10, 10]] * len(boxes))


def _route(obstacles, start, goal, size=(20.0, 10.0), stride=2):
    cmap = build_clearance_map(obstacles.inflated(ROBOT.inflation), [0, 0], size, 0.1)
    lo, hi = np.full(2, ROBOT.inflation), np.array(size) - ROBOT.inflation
    return find_route(cmap, np.array(start, float), np.array(goal, float), lo, hi, stride)


def test_a_wall_with_a_gap_is_passed_through_the_gap():
    # a wall across the field at x = 10 with a 1.4 m gap at y = 8
    wall = _walls([((10.0, 3.65), (0.15, 3.65)), ((10.0, 9.65), (0.15, 0.35 + 0.0))])
    r = _route(wall, (3.0, 3.0), (17.0, 3.0))
    assert r.status is RouteStatus.FOUND
    crossing = r.polyline[np.argmin(np.abs(r.polyline[:, 0] - 10.0))]
    assert 7.3 < crossing[1] < 9.3  # through the gap
    dense = np.concatenate([np.linspace(a, b, 50) for a, b in zip(r.polyline[:-1], r.polyline[1:], strict=True)])
    assert min_pseudo_distance(dense, wall.inflated(ROBOT.inflation)).min() >= -0.05
    assert r.length < 14.0 + 2 * 5.5  # no wild detour


def test_a_sealed_goal_has_no_route():
    ring = _walls([((15.0, 7.0), (2.0, 0.15)), ((15.0, 3.0), (2.0, 0.15)), ((13.0, 5.0), (0.15, 2.1)), ((17.0, 5.0), (0.15, 2.1))])
    assert _route(ring, (3.0, 3.0), (15.0, 5.0)).status is RouteStatus.NO_ROUTE


def test_a_passage_narrower_than_a_coarse_cell_is_not_lost():
    # free width between the inflated walls just above one fine cell: the coarse lattice may miss it,
    # the fine search must find it before the goal is declared unreachable
    gap = 2 * ROBOT.inflation + 0.15
    wall = _walls([((10.0, (5.0 - gap / 2) / 2), (0.15, (5.0 - gap / 2) / 2)),
                   ((10.0, 5.0 + gap / 2 + (5.0 - gap / 2) / 2), (0.15, (5.0 - gap / 2) / 2))])
    r = _route(wall, (3.0, 5.0), (17.0, 5.0), stride=4)
    assert r.status is RouteStatus.FOUND


def test_the_planner_reports_no_route_as_a_typed_failure():
    ring = _walls([((15.0, 7.0), (2.0, 0.15)), ((15.0, 3.0), (2.0, 0.15)), ((13.0, 5.0), (0.15, 2.1)), ((17.0, 5.0), (0.15, 2.1))])
    plan = GlobalPlanner(GlobalPlannerParams(), ROBOT).plan([3, 3], [15, 5], ring, ((0, 0), (20, 10)), np.random.default_rng(0))
    assert not plan.collision_free and plan.failure is PlanFailure.NO_ROUTE


def test_a_routed_plan_follows_an_s_shaped_corridor():
    walls = _walls([((6.0, 3.5), (0.15, 3.5)), ((12.0, 6.5), (0.15, 3.5))])
    plan = GlobalPlanner(GlobalPlannerParams(), ROBOT).plan([2, 2], [18, 8], walls, ((0, 0), (20, 10)), np.random.default_rng(1))
    assert plan.collision_free and plan.failure is PlanFailure.NONE
    assert plan.route is not None and len(plan.route) >= 4


def test_blocked_check_tests_only_new_obstacles():
    path = np.stack([np.linspace(0, 10, 101), np.zeros(101)], axis=1)
    check = BlockedCheck(ROBOT.inflation)
    far = ObstacleSet.circles([[2.0, 5.0], [8.0, -5.0]], 0.5)
    assert check.path_free(path, far) and check.checked == 0  # both far from the path's box
    assert check.path_free(path, far) and check.checked == 0
    near_not_on = ObstacleSet.concat([far, ObstacleSet.circles([[5.0, 0.7]], 0.3)])
    assert check.path_free(path, near_not_on) and check.checked == 1
    on = ObstacleSet.concat([near_not_on, ObstacleSet.circles([[7.0, 0.1]], 0.3)])
    assert not check.path_free(path, on) and check.checked == 1
