"""Random fields: seeded, of the asked density, start and goal clear, solvable."""

from __future__ import annotations

import math

import pytest
import shapely

from firmware_sim.world import World
from firmware_sim.world.random_field import random_field, resolve_scenario
from firmware_sim.world.reference_path import reference_path
from firmware_sim.world.scenario import ScenarioError


def test_same_seed_same_field_and_density_is_per_100_square_metres() -> None:
    a, b, c = random_field(3, density=1.5), random_field(3, density=1.5), random_field(4, density=1.5)
    assert a == b
    assert a != c
    assert len(a.obstacles) == round(1.5 * 900 / 100)


def test_fields_are_solvable_and_keep_start_and_goal_clear() -> None:
    for seed in range(3):
        sc = random_field(seed, density=3.0)
        World(sc)
        assert reference_path(sc) is not None
        for ob in sc.obstacles:
            for x, y in ((sc.start.x, sc.start.y), (sc.goal.x, sc.goal.y)):
                assert math.hypot(ob.center[0] - x, ob.center[1] - y) > 2.0


def test_coverage_fraction() -> None:
    sc = random_field(1, coverage=0.08)
    import numpy as np

    from firmware_sim.world.geometry import superquadric_outline

    shapes = []
    for ob in sc.obstacles:
        if ob.shape == "circle":
            shapes.append(shapely.Point(ob.center).buffer(ob.radius))
        else:
            shapes.append(shapely.Polygon(superquadric_outline(ob.semi_axes, ob.exponents, ob.yaw) + np.asarray(ob.center)))
    area = shapely.union_all(shapes).area / 900.0
    assert 0.07 <= area <= 0.11


def test_spec_strings() -> None:
    assert resolve_scenario("random:5:2").name == "random:5:2"
    assert resolve_scenario("random:5:6%").name == "random:5:6%"
    assert resolve_scenario("env1").name == "env1"
    for bad in ("random:x:2", "random:5", "random:5:abc", "random:5:99"):
        with pytest.raises(ScenarioError):
            resolve_scenario(bad)
