"""Scenario files: every error names its field; shipped scenarios load and the reachable ones are solvable."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from firmware_sim.world import World, load_scenario, scenario_from_toml, shipped_scenario_names
from firmware_sim.world.reference_path import reference_path
from firmware_sim.world.scenario import ScenarioError

HEAD = """
name = "t"
world = { width = 30, height = 30 }
start = { x = 2, y = 2, yaw = 0 }
goal = { x = 28, y = 28, tolerance = 0.3 }
time_limit = 100
"""


def test_integers_are_accepted_where_floats_are_expected() -> None:
    sc = scenario_from_toml(HEAD + '[[obstacles]]\nshape = "superquadric"\ncenter = [10, 10]\nsemi_axes = [2, 1]\nexponents = [2, 2]\n')
    assert sc.world.width == 30.0 and isinstance(sc.world.width, float)
    assert sc.obstacles[0].exponents == (2.0, 2.0)


@pytest.mark.parametrize(
    ("text", "field", "expected"),
    [
        (HEAD.replace('goal = { x = 28, y = 28, tolerance = 0.3 }\n', ""), "goal", "Field required"),
        (HEAD + '[[obstacles]]\nshape = "circle"\ncenter = [5, 5]\nradius = -1\n', "obstacles[0] (circle).radius", "greater than 0"),
        (HEAD + '[[obstacles]]\nshape = "triangle"\ncenter = [5, 5]\n', "obstacles[0]", "'circle', 'superquadric', 'polygon'"),
        (HEAD + '[[obstacles]]\nshape = "circle"\ncenter = [5, 5]\nradius = "big"\n', "obstacles[0] (circle).radius", "expected a number"),
        (HEAD + '[[obstacles]]\nshape = "circle"\ncenter = [5, 5]\nradius = true\n', "obstacles[0] (circle).radius", "expected a number"),
        (HEAD + '[[obstacles]]\nshape = "circle"\ncenter = [5, 5, 1]\nradius = 1\n', "obstacles[0] (circle).center", "at most 2 items"),
        (
            HEAD + '[[obstacles]]\nshape = "superquadric"\ncenter = [5, 5]\nsemi_axes = [1, 1]\nexponents = [0.5, 2]\n',
            "obstacles[0] (superquadric).exponents[0]",
            "greater than or equal to 1",
        ),
        (
            HEAD + '[[obstacles]]\nshape = "polygon"\nvertices = [[0, 0], [2, 2], [2, 0], [0, 2]]\n',
            "obstacles[0] (polygon)",
            "simple polygon",
        ),
        (HEAD + '[[obstacles]]\nshape = "polygon"\nvertices = [[0, 0], [2, 2]]\n', "obstacles[0] (polygon).vertices", "at least 3"),
        (
            HEAD + '[[obstacles]]\nshape = "circle"\ncenter = [5, 5]\nradius = 1\nvelocity = [1, 0]\nbounce = [[6, 0], [9, 9]]\n',
            "obstacles[0] (circle)",
            "must contain the obstacle's centre",
        ),
        (HEAD + '[[obstacles]]\nshape = "circle"\ncenter = [5, 5]\nradius = 1\ncolour = "red"\n', "obstacles[0] (circle).colour", "Extra inputs"),
        (HEAD.replace("time_limit = 100", "time_limit = 0"), "time_limit", "greater than 0"),
        (HEAD.replace("time_limit = 100", 'time_limit = 100\nexpect = "maybe"'), "expect", "'reachable' or 'unreachable'"),
        (HEAD.replace("width = 30,", "width = 30, depth = 3,"), "world.depth", "Extra inputs"),
        (HEAD.replace("x = 28, y = 28", "x = 31, y = 28"), "goal", "inside the world"),
        (HEAD + "[physics]\nsubstep = 0.5\n", "physics.substep", "less than or equal to 0.05"),
        (HEAD + "[physics]\nwheel_tau = 0.1\n", "physics.wheel_tau", "Extra inputs"),
    ],
)
def test_errors_name_the_field_and_the_expectation(text: str, field: str, expected: str) -> None:
    with pytest.raises(ScenarioError) as info:
        scenario_from_toml(text, "t.toml")
    msg = str(info.value)
    assert "t.toml" in msg
    assert field in msg, msg
    assert expected in msg, msg


def test_toml_syntax_error_is_a_scenario_error() -> None:
    with pytest.raises(ScenarioError, match="not valid TOML"):
        scenario_from_toml("name = \n", "broken.toml")


def test_unknown_names_and_paths(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match=r"shipped: .*env1"):
        load_scenario("env99")
    f = tmp_path / "mine.toml"
    f.write_text(HEAD)
    assert load_scenario(f).name == "t"
    assert load_scenario(str(f)).name == "t"


def test_a_start_touching_an_obstacle_is_refused() -> None:
    sc = scenario_from_toml(HEAD + '[[obstacles]]\nshape = "circle"\ncenter = [2.5, 2]\nradius = 0.3\n')
    with pytest.raises(ScenarioError, match="start"):
        World(sc)


def test_every_shipped_scenario_loads_and_reachable_ones_have_a_reference_path() -> None:
    names = shipped_scenario_names()
    for required in ("env1", "env2", "env3", "u_trap", "narrow_passage", "moving_crossing", "unreachable"):
        assert required in names
    for name in names:
        sc = load_scenario(name)
        World(sc)  # the start is free
        ref = reference_path(sc)
        if sc.expect == "reachable":
            assert ref is not None, name
            straight = math.hypot(sc.goal.x - sc.start.x, sc.goal.y - sc.start.y)
            assert ref.length >= straight - 1e-9
        else:
            assert ref is None, name


def test_paper_environments_are_on_a_30_m_field() -> None:
    for name in ("env1", "env2", "env3"):
        sc = load_scenario(name)
        assert (sc.world.width, sc.world.height) == (30.0, 30.0)
    assert len(load_scenario("env1").obstacles) == 2
    shapes = {o.shape for o in load_scenario("env3").obstacles}
    assert shapes == {"circle", "superquadric", "polygon"}


def test_u_trap_faces_the_start_with_the_straight_line_into_its_pocket() -> None:
    import shapely

    sc = load_scenario("u_trap")
    (trap,) = sc.obstacles
    poly = shapely.Polygon(trap.vertices)
    line = shapely.LineString([(sc.start.x, sc.start.y), (sc.goal.x, sc.goal.y)])
    assert line.intersects(poly)  # the straight line hits the back wall ...
    pocket = poly.convex_hull.difference(poly)
    assert pocket.area > 20.0 and line.intersects(pocket)  # ... after entering the pocket
    ref = reference_path(sc)
    assert ref is not None and ref.length > line.length + 1.0  # it must go around


def test_narrow_passage_is_just_wide_enough() -> None:
    from robotd.description import RobotParams

    sc = load_scenario("narrow_passage")
    r = RobotParams().inflation
    assert reference_path(sc, radius=r) is not None
    assert reference_path(sc, radius=0.51) is None  # a 1.0 m gap: no way through for a wider disc
