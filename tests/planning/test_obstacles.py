import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from robotd.planning.obstacles import (
    ObstacleSet,
    min_pseudo_distance,
    near,
    pseudo_distance,
    pseudo_distance_and_gradient,
)


def test_circle_is_eq12():
    # R = 1.5: D = |p - c|²/R² - 1
    obs = ObstacleSet.circles([[1.0, 2.0]], 1.5)
    d = pseudo_distance([[4.0, 2.0], [1.0, 2.0], [1.0, 3.5]], obs)[:, 0]
    assert d == pytest.approx([9 / 2.25 - 1, -1.0, 0.0])


def test_superquadric_eq11_with_yaw():
    # h = (2, 1), m = n = 2, yaw 90°: the long axis points along world y
    obs = ObstacleSet.superquadrics([[0.0, 0.0]], [[2.0, 1.0]], [[2.0, 2.0]], math.pi / 2)
    d = pseudo_distance([[0.0, 1.0], [0.5, 0.0], [1.0, 0.0]], obs)[:, 0]
    # (0,1) -> local (1, 0): (1/2)^4 - 1;  (0.5,0) -> local (0,-0.5): 0.5^4 - 1;  (1,0) -> (0,-1): 0
    assert d == pytest.approx([0.0625 - 1, 0.0625 - 1, 0.0])


def test_rejects_bad_shapes():
    with pytest.raises(ValueError):
        ObstacleSet.superquadrics([[0, 0]], [[1, 1]], [[0.5, 1]])
    with pytest.raises(ValueError):
        ObstacleSet.superquadrics([[0, 0]], [[0, 1]], [[1, 1]])


sq = st.tuples(
    st.floats(0.2, 3.0), st.floats(0.2, 3.0), st.floats(1.0, 5.0), st.floats(1.0, 5.0), st.floats(-math.pi, math.pi)
)


@settings(deadline=None)
@given(sq, st.floats(0, 2 * math.pi), st.floats(0.05, 3.0))
def test_sign_agrees_with_geometry(shape, phi, scale):
    """A point at `scale` times the surface point in direction phi is inside iff scale < 1."""
    h1, h2, m, n, yaw = shape
    assume(abs(scale - 1.0) > 1e-3)
    # surface point of |x/h1|^(2m) + |y/h2|^(2n) = 1 in direction phi
    c, s = math.cos(phi), math.sin(phi)
    # solve for r along (c, s): r^(2m) |c/h1|^(2m) + r^(2n) |s/h2|^(2n) = 1 by bisection
    lo, hi = 0.0, 10.0
    for _ in range(200):
        r = 0.5 * (lo + hi)
        f = (abs(r * c) / h1) ** (2 * m) + (abs(r * s) / h2) ** (2 * n) - 1
        lo, hi = (r, hi) if f < 0 else (lo, r)
    local = np.array([r * c, r * s]) * scale
    rot = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
    point = np.array([3.0, -1.0]) + rot @ local
    obs = ObstacleSet.superquadrics([[3.0, -1.0]], [[h1, h2]], [[m, n]], yaw)
    d = pseudo_distance(point, obs)[0]
    assert (d < 0) == (scale < 1)


@settings(deadline=None)
@given(sq, st.floats(-4, 4), st.floats(-4, 4))
def test_gradient_matches_finite_differences(shape, x, y):
    h1, h2, m, n, yaw = shape
    obs = ObstacleSet.superquadrics([[0.5, 0.2]], [[h1, h2]], [[m, n]], yaw)
    d, g = pseudo_distance_and_gradient(np.array([x, y]), obs)
    eps = 1e-6
    fd = [
        (pseudo_distance([x + eps, y], obs)[0] - pseudo_distance([x - eps, y], obs)[0]) / (2 * eps),
        (pseudo_distance([x, y + eps], obs)[0] - pseudo_distance([x, y - eps], obs)[0]) / (2 * eps),
    ]
    assert d[0] == pytest.approx(pseudo_distance([x, y], obs)[0])
    assert g[0] == pytest.approx(fd, rel=1e-4, abs=1e-4 * (1 + abs(d[0])))


@settings(deadline=None)
@given(sq, st.floats(0.05, 1.0), st.floats(0, 2 * math.pi))
def test_inflation_contains_the_minkowski_sum(shape, r, phi):
    """Every point within r of the true shape is inside the shape with semi-axes grown by r."""
    h1, h2, m, n, yaw = shape
    obs = ObstacleSet.superquadrics([[0.0, 0.0]], [[h1, h2]], [[m, n]], yaw)
    # a surface point and its outward normal (the gradient direction), then step r along it
    c, s = math.cos(phi), math.sin(phi)
    lo, hi = 0.0, 10.0
    for _ in range(200):
        rr = 0.5 * (lo + hi)
        f = (abs(rr * c) / h1) ** (2 * m) + (abs(rr * s) / h2) ** (2 * n) - 1
        lo, hi = (rr, hi) if f < 0 else (lo, rr)
    rot = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
    surface = rot @ np.array([rr * c, rr * s])
    _, g = pseudo_distance_and_gradient(surface, obs)
    normal = g[0] / np.linalg.norm(g[0])
    offset = surface + 0.999 * r * normal
    assert pseudo_distance(offset, obs.inflated(r))[0] <= 1e-9


def test_min_pseudo_distance_and_moving_obstacles():
    obs = ObstacleSet.circles([[0.0, 0.0], [10.0, 0.0]], [1.0, 1.0], velocity=[[1.0, 0.0], [0.0, 0.0]])
    assert min_pseudo_distance([5.0, 0.0], obs) == pytest.approx(24.0)
    # after 4 s the first circle's centre is at (4, 0): D = 1 - 1 = 0 at (5, 0)
    assert min_pseudo_distance([5.0, 0.0], obs, times=4.0) == pytest.approx(0.0)
    assert pseudo_distance([[5.0, 0.0], [5.0, 0.0]], obs, times=np.array([0.0, 4.0]))[:, 0] == pytest.approx([24.0, 0.0])
    assert min_pseudo_distance([5.0, 0.0], ObstacleSet.empty()) == math.inf


def test_near_and_subset():
    obs = ObstacleSet.circles([[0.0, 0.0], [10.0, 0.0], [3.0, 0.0]], [0.5, 0.5, 0.5], velocity=[[0, 0], [-2, 0], [0, 0]])
    assert len(near(obs, [0, 0], 1.0)) == 1
    assert len(near(obs, [0, 0], 3.0)) == 2
    assert len(near(obs, [0, 0], 3.0, horizon=4.0)) == 3  # the moving one comes within reach
    assert ObstacleSet.concat([obs.subset([0]), obs.subset([2])]).center.tolist() == [[0, 0], [3, 0]]


def test_near_measures_to_the_box_so_far_walls_drop_out():
    wall = ObstacleSet.superquadrics([[15.0, -1.0]], [[15.0, 1.0]], [[10.0, 1.0]])  # the lower border slab
    assert len(near(wall, [5.0, 1.5], 2.0)) == 1  # 1.5 m above its face
    assert len(near(wall, [5.0, 4.0], 2.0)) == 0  # 4 m away, though its bounding circle is 15 m wide
    turned = ObstacleSet.superquadrics([[0.0, 0.0]], [[3.0, 0.2]], [[2.0, 2.0]], np.pi / 2)
    assert len(near(turned, [0.0, 3.5], 0.6)) == 1 and len(near(turned, [3.5, 0.0], 0.6)) == 0


def test_mixed_sets_keep_the_obstacle_order():
    mixed = ObstacleSet.concat(
        [
            ObstacleSet.circles([[0.0, 0.0]], 1.0),
            ObstacleSet.superquadrics([[3.0, 0.0]], [[1.0, 0.5]], [[2.0, 3.0]], 0.4),
            ObstacleSet.circles([[0.0, 4.0]], 0.5, velocity=[[1.0, 0.0]]),
        ]
    )
    pts = np.random.default_rng(0).uniform(-2, 5, (7, 3, 2))
    times = np.linspace(0, 1, 3)[None, :]
    d, g = pseudo_distance_and_gradient(pts, mixed, times)
    for k in range(3):
        dk, gk = pseudo_distance_and_gradient(pts, mixed.subset([k]), times)
        assert d[..., k] == pytest.approx(dk[..., 0])
        assert g[..., k, :] == pytest.approx(gk[..., 0, :])
    assert pseudo_distance(pts, mixed, times) == pytest.approx(d)
