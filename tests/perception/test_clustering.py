"""Points -> clusters -> circles."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from robotd.perception.clustering import ArcFitParams, cluster_labels, fit_arc_circle, fit_circles, fit_known_radius


def ring(centre, r, n=40, a0=0.0, a1=2 * math.pi, noise=0.0, seed=0):
    a = np.linspace(a0, a1, n)
    pts = np.stack([centre[0] + r * np.cos(a), centre[1] + r * np.sin(a)], axis=1)
    return pts + np.random.default_rng(seed).normal(0.0, noise, pts.shape)


def covered(points, centres, radii, tol=1e-9):
    d = np.linalg.norm(points[:, None, :] - centres[None, :, :], axis=2) - radii[None, :]
    return (d.min(axis=1) <= tol).all()


def test_two_separate_obstacles_give_two_circles():
    pts = np.concatenate([ring((2.0, 1.0), 0.3), ring((5.0, -1.0), 0.5)])
    centres, radii = fit_circles(pts, cluster_distance=0.3, max_circle_radius=1.0)
    order = np.argsort(centres[:, 0])
    np.testing.assert_allclose(centres[order], [[2.0, 1.0], [5.0, -1.0]], atol=0.02)
    np.testing.assert_allclose(radii[order], [0.3, 0.5], atol=0.02)


def test_l_shaped_cluster_is_split_into_several_circles():
    arm1 = np.stack([np.linspace(0.0, 2.0, 41), np.zeros(41)], axis=1)
    arm2 = np.stack([np.zeros(41), np.linspace(0.0, 2.0, 41)], axis=1)
    pts = np.concatenate([arm1, arm2])
    assert len(np.unique(cluster_labels(pts, 0.2))) == 1  # one cluster to begin with
    centres, radii = fit_circles(pts, cluster_distance=0.2, max_circle_radius=0.6)
    assert len(radii) >= 4
    assert (radii <= 0.6 + 1e-9).all()
    assert covered(pts, centres, radii)
    # the single enclosing circle would be centred near (1, 1), in the free corner of the L
    assert np.min(np.linalg.norm(centres - [1.0, 1.0], axis=1)) > 0.5


def test_small_cluster_stays_one_circle():
    pts = ring((0.0, 0.0), 0.2, n=12)
    _centres, radii = fit_circles(pts, cluster_distance=0.3, max_circle_radius=0.5)
    assert len(radii) == 1 and radii[0] == pytest.approx(0.2, abs=1e-3)


def test_bad_and_empty_input():
    c, r = fit_circles(np.zeros((0, 2)), cluster_distance=0.3, max_circle_radius=0.5)
    assert c.shape == (0, 2) and r.shape == (0,)
    pts = np.array([[1.0, 1.0], [np.nan, 2.0], [np.inf, 0.0], [1.1, 1.0]])
    c, r = fit_circles(pts, cluster_distance=0.3, max_circle_radius=0.5)
    assert len(r) == 1
    np.testing.assert_allclose(c[0], [1.05, 1.0], atol=1e-6)
    c, r = fit_circles(np.array([[3.0, 4.0]]), cluster_distance=0.3, max_circle_radius=0.5)
    np.testing.assert_allclose(c, [[3.0, 4.0]]) and np.testing.assert_allclose(r, [0.0], atol=1e-6)
    with pytest.raises(ValueError, match="cluster_distance"):
        fit_circles(pts, cluster_distance=0.0, max_circle_radius=0.5)


def test_arc_fit_puts_the_centre_behind_the_visible_side():
    viewpoint = np.array([0.0, 0.0])
    centre, r = np.array([2.0, 0.0]), 0.4
    # the side facing the viewpoint: angles around pi (the near side), with 5 mm noise
    arc = ring(centre, r, n=30, a0=math.pi - 1.2, a1=math.pi + 1.2, noise=0.005, seed=3)
    c_mec, _r_mec = fit_circles(arc, cluster_distance=0.2, max_circle_radius=1.0)
    c_arc, r_arc = fit_circles(arc, cluster_distance=0.2, max_circle_radius=1.0, viewpoint=viewpoint)
    err_mec = np.linalg.norm(c_mec[0] - centre)
    err_arc = np.linalg.norm(c_arc[0] - centre)
    assert err_mec > 0.1  # the enclosing circle sits on the chord, in front of the centre
    assert err_arc < 0.03
    assert r - 0.02 < r_arc[0] < r + 0.06  # covers every point: never much smaller
    assert covered(arc, c_arc, r_arc)
    # the free least-squares circle alone (no wedge model) finds it as well on this clean arc
    c_free, _r_free = fit_circles(arc, cluster_distance=0.2, max_circle_radius=1.0, viewpoint=viewpoint,
                                 arc_fit=ArcFitParams(wedge=False))
    assert np.linalg.norm(c_free[0] - centre) < 0.03


def test_wedge_fit_on_a_short_noisy_arc_far_away():
    """Far away, a camera sees a shallow arc with range noise: a free circle fit is ill-posed,
    the wedge model (circle tangent to the bearings that bound the cluster) is not."""
    viewpoint = np.array([0.0, 0.0])
    centre, r = np.array([4.0, 0.5]), 0.3
    bearing = math.atan2(centre[1], centre[0])
    half = math.asin(r / np.linalg.norm(centre))
    b = np.linspace(bearing - 0.85 * half, bearing + 0.85 * half, 12)
    u = np.stack([np.cos(b), np.sin(b)], axis=1)
    t = u @ centre
    ranges = t - np.sqrt(t**2 - (centre @ centre - r * r))  # first hit along each bearing
    ranges = ranges + np.random.default_rng(5).normal(0.0, 0.03, len(b))
    pts = u * ranges[:, None]
    c_mec, _ = fit_circles(pts, cluster_distance=0.3, max_circle_radius=1.0)
    c_w, r_w = fit_circles(pts, cluster_distance=0.3, max_circle_radius=1.0, viewpoint=viewpoint)
    assert np.linalg.norm(c_mec[0] - centre) > 0.15
    assert np.linalg.norm(c_w[0] - centre) < 0.1
    assert covered(pts, c_w, r_w)


def test_arc_fit_refuses_concave_arcs():
    # an ultrasonic beam's points: an arc centred on the sensor, concave towards it
    sensor = np.array([0.0, 0.0])
    arc = ring(sensor, 1.5, n=15, a0=-0.25, a1=0.25)
    c_vp, r_vp = fit_circles(arc, cluster_distance=0.3, max_circle_radius=1.0, viewpoint=sensor)
    c, r = fit_circles(arc, cluster_distance=0.3, max_circle_radius=1.0)
    np.testing.assert_allclose(c_vp, c) and np.testing.assert_allclose(r_vp, r)
    assert np.linalg.norm(c_vp[0]) > 1.3  # nowhere near the sensor


def test_least_squares_circle_is_exact_on_exact_points():
    c, r, rms = fit_arc_circle(ring((-3.0, 7.0), 0.8, n=9, a0=0.3, a1=1.9))
    np.testing.assert_allclose(c, [-3.0, 7.0], atol=1e-9)
    assert r == pytest.approx(0.8, abs=1e-9) and rms < 1e-9
    _, r_line, _ = fit_arc_circle(np.stack([np.arange(5.0), np.zeros(5)], axis=1))
    assert math.isnan(r_line)  # collinear: no circle


finite = st.floats(-20.0, 20.0, allow_nan=False, width=64)


@settings(max_examples=60, deadline=None)
@given(
    pts=arrays(np.float64, st.tuples(st.integers(1, 120), st.just(2)), elements=finite),
    cluster_distance=st.floats(0.05, 3.0),
    max_r=st.floats(0.1, 5.0),
    use_viewpoint=st.booleans(),
)
def test_every_point_is_covered_and_no_circle_is_too_big(pts, cluster_distance, max_r, use_viewpoint):
    vp = np.array([0.5, -0.5]) if use_viewpoint else None
    centres, radii = fit_circles(pts, cluster_distance=cluster_distance, max_circle_radius=max_r, viewpoint=vp)
    assert centres.shape == (len(radii), 2)
    assert covered(pts, centres, radii, tol=1e-7)
    # a fitted round obstacle keeps its own size up to radius_slack x max_r; split pieces stay within max_r
    limit = ArcFitParams().radius_slack * max_r if use_viewpoint else max_r
    assert (radii <= limit + 1e-7).all()


def test_a_round_obstacle_a_bit_larger_than_max_radius_keeps_its_arc_fit():
    """moving_crossing's r = 0.8 m crosser against the default max_circle_radius 0.8: the arc fit
    must not flip, frame by frame, to the enclosing circle of the visible half (smaller, its centre
    towards the viewer): the tracker would read that flip as a sideways velocity."""
    viewpoint = np.array([0.0, 0.0])
    centre = np.array([2.0, 0.5])
    for r, seed in ((0.8, 1), (0.82, 2), (0.85, 3)):
        towards = math.atan2(-centre[1], -centre[0])
        arc = ring(centre, r, n=40, a0=towards - 1.2, a1=towards + 1.2, noise=0.005, seed=seed)
        c, radii = fit_circles(arc, cluster_distance=0.3, max_circle_radius=0.8, viewpoint=viewpoint)
        assert len(radii) == 1
        assert np.linalg.norm(c[0] - centre) < 0.12, r  # the visible half's enclosing circle: 0.29 m off
        assert abs(radii[0] - r) < 0.1, r


def test_a_known_radius_places_a_circle_from_a_short_arc():
    # 40 degrees of a 0.8 m circle, started 0.3 m off: the fixed radius places the centre, where a
    # free fit of so short an arc is loose
    arc = ring((2.0, 1.0), 0.8, n=12, a0=math.radians(160), a1=math.radians(200))
    centre, rms = fit_known_radius(arc, [2.2, 1.2], 0.8)
    assert centre == pytest.approx([2.0, 1.0], abs=1e-6) and rms < 1e-6
    noisy = ring((2.0, 1.0), 0.8, n=12, a0=math.radians(160), a1=math.radians(200), noise=0.01)
    centre, rms = fit_known_radius(noisy, [2.2, 1.2], 0.8)
    assert abs(centre[0] - 2.0) < 0.03 and rms < 0.02  # along the arc's bisector: well placed
    bad, rms = fit_known_radius(arc[:2], [2.2, 1.2], 0.8)
    assert np.isnan(bad).all() and rms == math.inf
