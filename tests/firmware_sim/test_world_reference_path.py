"""The reference path: exact in simple cases, a lower bound for any collision-free disc path."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from firmware_sim.world.reference_path import free_space, reference_path

from .world_helpers import scenario


def test_empty_field_is_the_straight_line() -> None:
    ref = reference_path(scenario())
    assert ref is not None
    assert ref.length == pytest.approx(16.0)
    np.testing.assert_allclose(ref.path, [[2.0, 5.0], [18.0, 5.0]])


def test_around_one_circle_matches_the_tangent_arc_tangent_length() -> None:
    r_robot, r_obs = 0.3, 1.0
    ref = reference_path(scenario([{"shape": "circle", "center": [10.0, 5.0], "radius": r_obs}]), radius=r_robot)
    assert ref is not None
    big_r, a = r_obs + r_robot, 8.0
    exact = 2.0 * math.sqrt(a * a - big_r * big_r) + big_r * (math.pi - 2.0 * math.acos(big_r / a))
    assert exact * 0.998 <= ref.length <= exact + 1e-9  # inscribed polygon: never longer than the truth
    # the path clears the obstacle by the radius (to the polygon's chord error)
    d = shapely.distance(shapely.LineString(ref.path), shapely.Point(10.0, 5.0))
    assert d >= big_r * math.cos(math.pi / 32) - 1e-9


def test_non_convex_trap_is_escaped_around_the_outside() -> None:
    u = [[8, 3], [12, 3], [12, 7], [8, 7], [8, 6.6], [11.6, 6.6], [11.6, 3.4], [8, 3.4]]
    ref = reference_path(scenario([{"shape": "polygon", "vertices": u}]), radius=0.3)
    assert ref is not None
    grown = shapely.Polygon(u).buffer(0.3 * math.cos(math.pi / 16) - 1e-9)  # arcs are inscribed 4-segment quarters
    assert not shapely.LineString(ref.path).intersects(grown)
    # around a corner of the U: at least start -> (8 - .3, 7.3) -> (12.3, 7.3) -> goal, roughly
    assert ref.length > 16.0 + 0.5


def test_closed_off_goal_is_unreachable_and_a_blocked_start_too() -> None:
    ring = [
        {"shape": "polygon", "vertices": [[14, 2], [17, 2], [17, 2.5], [14, 2.5]]},
        {"shape": "polygon", "vertices": [[14, 7.5], [17, 7.5], [17, 8], [14, 8]]},
        {"shape": "polygon", "vertices": [[14, 2], [14.5, 2], [14.5, 8], [14, 8]]},
        {"shape": "polygon", "vertices": [[16.5, 2], [17, 2], [17, 8], [16.5, 8]]},
    ]
    assert reference_path(scenario(ring, goal={"x": 15.5, "y": 5.0})) is None
    wall = [{"shape": "polygon", "vertices": [[10, 0], [10.5, 0], [10.5, 10], [10, 10]]}]
    assert reference_path(scenario(wall)) is None
    near = [{"shape": "circle", "center": [2.0, 5.6], "radius": 0.4}]  # start within 0.3 + 0.4 m
    assert reference_path(scenario(near), radius=0.3) is None


def test_reference_is_a_lower_bound_for_random_free_polylines() -> None:
    obstacles = [
        {"shape": "circle", "center": [6.0, 5.0], "radius": 1.0},
        {"shape": "superquadric", "center": [12.0, 4.0], "semi_axes": [1.5, 0.7], "exponents": [3, 2], "yaw": 0.5},
        {"shape": "polygon", "vertices": [[14, 6], [16, 6], [16, 9], [15.5, 9], [15.5, 6.5], [14, 6.5]]},
    ]
    sc = scenario(obstacles)
    ref = reference_path(sc, radius=0.3)
    assert ref is not None
    truth = free_space(sc, 0.3 + 1e-6)  # a slightly stricter free space than the reference's
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(400):
        mids = rng.uniform([1, 1], [19, 9], size=(3, 2))
        mids = mids[np.argsort(mids[:, 0])]
        line = shapely.LineString(np.vstack([[2.0, 5.0], mids, [18.0, 5.0]]))
        if truth.covers(line):
            checked += 1
            assert ref.length <= line.length + 1e-9
    assert checked > 5
