"""Ultrasonic geometry: ranges -> world-frame arc points and free space, hand-computed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hal.ultrasonic import UltrasonicSensorConfig, paper_layout
from robotd.description import MountPose
from robotd.perception.ultrasonic import (
    UltrasonicArray,
    _cone_reach,
    arc_circles,
    arcs_explained,
    beam_free,
    beam_points,
    explaining_circles,
    free_space_limits,
)

# Robot at (1, 2) facing +y; sensor 0.375 m ahead and 0.1 m left of base_link, looking ahead.
POSE = np.array([1.0, 2.0, math.pi / 2])
SENSOR_XY = (0.9, 2.375)  # (1 - 0.1, 2 + 0.375)


def array(**kw: float) -> UltrasonicArray:
    cfg = UltrasonicSensorConfig(
        name="front", mount=MountPose(x=0.375, y=0.1, yaw=0.0), cone_half_angle=math.radians(15), **kw
    )
    return UltrasonicArray.from_configs([cfg])


def test_arc_points_for_a_known_pose_and_mount() -> None:
    pts, sensor = beam_points(array(), [2.0], POSE, points_per_beam=3)
    c75, s75 = math.cos(math.radians(75)), math.sin(math.radians(75))
    expected = [
        (0.9 + 2 * c75, 2.375 + 2 * s75),  # beam axis - 15 deg = 75 deg in the world
        (0.9, 4.375),  # on the axis
        (0.9 - 2 * c75, 2.375 + 2 * s75),  # 105 deg
    ]
    assert pts == pytest.approx(np.array(expected), abs=1e-12)
    assert sensor.tolist() == [0, 0, 0]


def test_every_arc_point_is_at_the_measured_range_inside_the_cone() -> None:
    arr = UltrasonicArray.from_configs(paper_layout())
    pose = np.array([3.0, -1.0, 0.7])
    ranges = np.array([1.0, 2.5, 0.3, 3.9])
    pts, sensor = beam_points(arr, ranges, pose, points_per_beam=9)
    assert pts.shape == (36, 2)
    sp = arr.sensor_poses(pose)[sensor]
    rel = pts - sp[:, :2]
    assert np.hypot(*rel.T) == pytest.approx(ranges[sensor])
    bearing = (np.arctan2(rel[:, 1], rel[:, 0]) - sp[:, 2] + np.pi) % (2 * np.pi) - np.pi
    assert np.all(np.abs(bearing) <= arr.half_angles[sensor] + 1e-12)
    assert bearing.min() == pytest.approx(-math.radians(15)) and bearing.max() == pytest.approx(math.radians(15))


@pytest.mark.parametrize("value", [math.inf, math.nan, 4.5, 0.1, -1.0])
def test_no_points_without_an_echo_in_range(value: float) -> None:
    pts, sensor = beam_points(array(), [value], POSE)
    assert pts.shape == (0, 2) and sensor.shape == (0,)


def test_free_space_inside_the_cone_short_of_the_echo() -> None:
    arr = array()
    # free up to 2 cos(15 deg) - 0.15 = 1.782 m from the sensor along the cone
    assert free_space_limits(arr, [2.0], 0.15) == pytest.approx([2 * math.cos(math.radians(15)) - 0.15])
    b20 = math.radians(90 + 20)
    q = np.array(
        [
            (0.9, 2.375 + 1.0),  # on the axis, 1 m out: free
            (0.9, 2.375 + 1.9),  # just short of the echo, beyond the chord: not known free
            (0.9 + 1.0 * math.cos(b20), 2.375 + 1.0 * math.sin(b20)),  # 20 deg off the axis: outside the cone
            (0.9, 2.375 + 0.1),  # in the blind zone (min_range 0.2)
            (0.9, 2.375 - 1.0),  # behind the sensor
        ]
    )
    assert beam_free(arr, [2.0], POSE, q).tolist() == [True, False, False, False, False]


def test_nothing_in_range_frees_the_cone_up_to_max_range() -> None:
    arr = array()
    q = np.array([(0.9, 2.375 + 3.8), (0.9, 2.375 + 3.9)])
    assert beam_free(arr, [math.inf], POSE, q).tolist() == [True, False]  # max_range 4 - margin 0.15


def test_no_information_frees_nothing() -> None:
    arr = array()
    q = np.array([(0.9, 3.0)])
    assert beam_free(arr, [math.nan], POSE, q).tolist() == [False]
    assert beam_free(arr, [0.1], POSE, q).tolist() == [False]  # a blind-zone value is not an echo


def test_ranges_from_a_mapping() -> None:
    arr = UltrasonicArray.from_configs(paper_layout())
    ranges, unknown = arr.ranges_from({"left": 1.5, "right": math.inf, "rear": 2.0, "front_left": "x"})  # type: ignore[dict-item]
    assert ranges[2] == 1.5 and ranges[3] == math.inf
    assert math.isnan(ranges[0]) and math.isnan(ranges[1])  # unusable and missing
    assert unknown == ["rear"]


def test_an_arc_is_explained_by_a_point_at_its_range_in_its_cone() -> None:
    arr = array()
    assert arcs_explained(arr, [2.0], POSE, [(0.9, 2.375 + 2.05)], 0.15).tolist() == [True]
    assert arcs_explained(arr, [2.0], POSE, [(0.9, 2.375 + 1.5)], 0.15).tolist() == [False]  # too near
    off = math.radians(90 + 30)
    far_side = (0.9 + 2.0 * math.cos(off), 2.375 + 2.0 * math.sin(off))
    assert arcs_explained(arr, [2.0], POSE, [far_side], 0.15).tolist() == [False]  # outside the cone
    assert arcs_explained(arr, [math.inf], POSE, [(0.9, 4.4)], 0.15).tolist() == [False]  # no echo


def test_arc_circles_for_a_known_pose_and_mount() -> None:
    # r = 2, h = 15 deg, at most 0.2 m: asin(0.1) = 5.74 deg per half sub-arc -> 3 sub-arcs of
    # 10 deg, each covered by the circle on its chord: radius 2 sin 5 deg, centre 2 cos 5 deg out
    centres, radii, sensor = arc_circles(array(), [2.0], POSE, 0.2)
    assert radii == pytest.approx([2 * math.sin(math.radians(5))] * 3)
    d = 2 * math.cos(math.radians(5))
    bearings = [math.radians(b) for b in (80.0, 90.0, 100.0)]  # world bearings: axis at 90 deg
    expected = [(SENSOR_XY[0] + d * math.cos(b), SENSOR_XY[1] + d * math.sin(b)) for b in bearings]
    assert centres == pytest.approx(np.array(expected), abs=1e-12)
    assert sensor.tolist() == [0, 0, 0]


@pytest.mark.parametrize("r", [0.25, 1.0, 2.5, 4.0])
def test_arc_circles_cover_the_arc_and_hug_it(r: float) -> None:
    arr = UltrasonicArray.from_configs(paper_layout())
    pose = np.array([1.0, -2.0, 2.0])
    ranges = np.full(4, r)
    centres, radii, sensor = arc_circles(arr, ranges, pose, 0.2)
    assert np.all(radii <= 0.2 + 1e-12)
    dense, dense_sensor = beam_points(arr, ranges, pose, points_per_beam=301)
    for s in range(4):
        pts = dense[dense_sensor == s]
        c, rad = centres[sensor == s], radii[sensor == s]
        d = np.hypot(pts[:, None, 0] - c[None, :, 0], pts[:, None, 1] - c[None, :, 1])
        assert (d <= rad[None, :] + 1e-9).any(axis=1).all()  # every arc point covered
        origin = arr.sensor_poses(pose)[s, :2]
        nearest = np.hypot(*(c - origin).T) - rad
        assert nearest.min() >= r - 2 * 0.2 - 1e-9  # the cover never reaches far into the free cone


def test_no_arc_circles_without_echoes() -> None:
    centres, radii, sensor = arc_circles(array(), [math.inf], POSE, 0.2)
    assert centres.shape == (0, 2) and radii.shape == (0,) and sensor.shape == (0,)
    with pytest.raises(ValueError):
        arc_circles(array(), [1.0], POSE, 0.0)


def _ray_cast_echo(arr: UltrasonicArray, pose: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> float:
    """The nearest circle point over 20001 rays across the cone (the brute-force yardstick)."""
    sx, sy, yaw = arr.sensor_poses(pose)[0]
    a = yaw + np.linspace(-arr.half_angles[0], arr.half_angles[0], 20001)
    u = np.column_stack([np.cos(a), np.sin(a)])
    best = math.inf
    for c, r in zip(centres, radii, strict=True):
        rel = c - np.array([sx, sy])
        b = u @ rel
        disc = b * b - (rel @ rel - r * r)
        t = b - np.sqrt(np.where(disc >= 0, disc, np.nan))
        hit = np.isfinite(t) & (t >= 0)
        if hit.any():
            best = min(best, float(t[hit].min()))
    return best


@pytest.mark.parametrize(
    "centre, radius",
    [
        ((0.9, 4.375), 0.3),  # straight ahead: rho - R
        ((1.6, 4.375), 0.3),  # centre outside the cone (19 deg off), the circle reaches in
        ((1.4, 3.6), 0.45),  # close and large, centre outside the cone
        ((2.5, 4.0), 0.2),  # nowhere near the cone
        ((0.2, 6.0), 1.0),
    ],
)
def test_cone_reach_is_the_nearest_circle_point_inside_the_cone(centre: tuple[float, float], radius: float) -> None:
    arr = array()
    c, r = np.array([centre]), np.array([radius])
    want = _ray_cast_echo(arr, POSE, c, r)
    got = float(_cone_reach(arr, POSE, c, r)[0].min(axis=0)[0])
    if math.isinf(want):
        assert math.isinf(got)
    else:
        assert got == pytest.approx(want, abs=2e-3)


def test_cone_reach_of_several_circles_is_the_nearest() -> None:
    arr = array()
    c, r = np.array([[0.9, 4.375], [1.6, 3.6], [0.9, 3.0]]), np.array([0.3, 0.3, 0.1])
    assert float(_cone_reach(arr, POSE, c, r)[0].min(axis=0)[0]) == pytest.approx(_ray_cast_echo(arr, POSE, c, r), abs=2e-3)


def test_explaining_circles_hold_a_point_at_the_echo_in_the_cone() -> None:
    arr = array()
    # sensor at (0.9, 2.375) looking +y; an echo at 2.0 m
    c = np.array([[0.9, 4.6], [0.9, 3.2], [3.0, 4.4], [1.2, 4.3]])  # surface at 2.0; 0.6 short; outside; chord circle
    r = np.array([0.225, 0.2, 0.3, 0.2])
    assert explaining_circles(arr, [2.0], POSE, c[[0]], r[[0]], 0.15, 0.15).tolist() == [0]
    assert explaining_circles(arr, [2.0], POSE, c[[1]], r[[1]], 0.15, 0.15).tolist() == [-1]  # short of the echo
    assert explaining_circles(arr, [2.0], POSE, c[[2]], r[[2]], 0.15, 0.15).tolist() == [-1]  # not in the cone
    assert explaining_circles(arr, [2.0], POSE, c[[3]], r[[3]], 0.15, 0.15).tolist() == [0]  # its nearest point 0.2 short
    assert explaining_circles(arr, [2.0], POSE, c, r, 0.15, 0.15).tolist() == [3]  # of two, the nearer
    assert explaining_circles(arr, [3.0], POSE, c[[0]], r[[0]], 0.15, 0.15).tolist() == [-1]  # an echo beyond it
    assert explaining_circles(arr, [math.inf], POSE, c, r, 0.15, 0.15).tolist() == [-1]  # no echo, nothing explained
    # an echo that shows the circle's centre free cannot be its echo, though the circle reaches it
    big = np.array([[0.9, 3.6]]), np.array([0.8])
    assert explaining_circles(arr, [2.0], POSE, *big, 0.15, 0.15).tolist() == [-1]
    assert explaining_circles(arr, [1.3], POSE, *big, 0.15, 0.15).tolist() == [0]  # inside it, beyond the free part
    assert explaining_circles(arr, [0.5], POSE, *big, 0.15, 0.15).tolist() == [0]
