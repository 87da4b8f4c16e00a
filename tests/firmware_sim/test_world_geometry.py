"""True geometry: footprint clearance, collision, ray casting, outlines, moving obstacles."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from firmware_sim.world.geometry import point_to_rectangle_distance, superquadric_outline
from firmware_sim.world.motion import centre_at

from .world_helpers import world

# the robot: 0.75 m x 0.4 m, centred on the pose (RobotParams)
HALF_L, HALF_W = 0.375, 0.2

U_SHAPE = [[8, 3], [12, 3], [12, 7], [8, 7], [8, 6.6], [11.6, 6.6], [11.6, 3.4], [8, 3.4]]  # open to -x


def test_clearance_to_a_circle_ahead_and_to_the_side() -> None:
    w = world([{"shape": "circle", "center": [5.0, 5.0], "radius": 1.0}])
    # nose at x = 2.375, circle surface at x = 4
    assert w.clearance() == pytest.approx(4.0 - (2.0 + HALF_L))
    # beside the robot: circle centre straight to the left of the pose
    assert w.clearance(pose=[5.0, 2.0, 0.0]) == pytest.approx(3.0 - 1.0 - HALF_W)
    # turned by 90 degrees the long side faces it
    assert w.clearance(pose=[5.0, 2.0, math.pi / 2]) == pytest.approx(3.0 - 1.0 - HALF_L)


def test_clearance_to_a_corner_is_euclidean() -> None:
    w = world([{"shape": "circle", "center": [5.0, 5.0], "radius": 0.5}])
    pose = [5.0 - 1.0 - HALF_L, 5.0 - 1.0 - HALF_W, 0.0]  # circle centre 1 m right, 1 m up of the corner
    assert w.clearance(pose=pose) == pytest.approx(math.sqrt(2.0) - 0.5)


def test_border_is_a_wall() -> None:
    w = world()
    assert w.wall_clearance() == pytest.approx(2.0 - HALF_L)
    assert w.clearance(pose=[0.5, 5.0, 0.0]) == pytest.approx(0.5 - HALF_L)
    assert w.clearance(pose=[0.3, 5.0, 0.0]) == 0.0  # the tail leaves the field
    assert w.clearance(pose=[10.0, 9.9, math.pi / 2]) == 0.0


def test_non_convex_polygon_pocket_is_free_inside() -> None:
    w = world([{"shape": "polygon", "vertices": U_SHAPE}])
    inside = [10.0, 5.0, 0.0]  # in the pocket: back wall at x = 11.6, arms at y = 3.4 and 6.6
    assert w.clearance(pose=inside) == pytest.approx(min(11.6 - 10.0 - HALF_L, 6.6 - 5.0 - HALF_W))
    # the polygon's centroid lies in the pocket, yet the pose there is free
    centroid = shapely.Polygon(U_SHAPE).centroid
    assert w.clearance(pose=[centroid.x, centroid.y, 0.0]) > 0.0
    assert w.clearance(pose=[11.8, 5.0, 0.0]) == 0.0  # across the back wall


def test_superquadric_clearance_along_its_axes() -> None:
    sq = {"shape": "superquadric", "center": [10.0, 5.0], "semi_axes": [2.0, 1.0], "exponents": [2, 2], "yaw": 0.0}
    w = world([sq])
    assert w.clearance(pose=[6.0, 5.0, 0.0]) == pytest.approx(8.0 - 6.0 - HALF_L, abs=1e-6)
    assert w.clearance(pose=[10.0, 8.0, 0.0]) == pytest.approx(8.0 - 6.0 - HALF_W, abs=1e-6)
    rotated = dict(sq, yaw=math.pi / 2)  # now 2 m along y and 1 m along x
    assert world([rotated]).clearance(pose=[6.0, 5.0, 0.0]) == pytest.approx(9.0 - 6.0 - HALF_L, abs=1e-6)


def test_superquadric_outline_lies_on_the_curve() -> None:
    pts = superquadric_outline([2.0, 0.5], [3.0, 1.5], yaw=0.0)
    f = np.abs(pts[:, 0] / 2.0) ** 6 + np.abs(pts[:, 1] / 0.5) ** 3
    np.testing.assert_allclose(f, 1.0, atol=1e-9)


def test_point_to_rectangle_signed_distance() -> None:
    d = point_to_rectangle_distance([[1.0, 0.0], [0.0, 0.0], [0.375, 0.2], [1.375, 1.2]], [0.0, 0.0, 0.0], 0.75, 0.4)
    np.testing.assert_allclose(d, [1.0 - HALF_L, -HALF_W, 0.0, math.sqrt(2.0)])


def test_raycast_hits_circle_polygon_superquadric_and_walls() -> None:
    w = world(
        [
            {"shape": "circle", "center": [5.0, 5.0], "radius": 1.0},
            {"shape": "polygon", "vertices": U_SHAPE},
            {"shape": "superquadric", "center": [15.0, 5.0], "semi_axes": [1.0, 1.0], "exponents": [4, 4]},
        ]
    )
    origins = np.array([[2.0, 5.0], [2.0, 5.0], [2.0, 5.0], [9.0, 5.0], [9.0, 5.0], [15.0, 8.0], [5.0, 5.0], [18.0, 1.0]])
    angles = np.array([0.0, math.pi, math.pi / 2, 0.0, math.pi / 2, -math.pi / 2, 0.0, 0.0])
    r = w.raycast(origins, angles, 20.0)
    expected = [
        2.0,  # circle surface at x = 4
        2.0,  # west wall
        5.0,  # north wall
        11.6 - 9.0,  # from inside the U's pocket to its back wall
        6.6 - 5.0,  # to the upper arm
        8.0 - 6.0,  # flat top of the boxy superquadric, |y'| = 1 at x' = 0
        0.0,  # inside the circle
        2.0,  # east wall
    ]
    np.testing.assert_allclose(r, expected, atol=1e-9)


def test_raycast_beyond_max_range_is_inf_and_shapes_are_checked() -> None:
    w = world([{"shape": "circle", "center": [5.0, 5.0], "radius": 1.0}])
    r = w.raycast([[2.0, 5.0], [2.0, 5.0]], [0.0, math.atan2(1.0, 3.0)], 1.5)
    assert np.all(np.isinf(r))
    # a ray grazing the circle's tangent, and one just missing it
    a = math.asin(1.0 / 3.0)
    r2 = w.raycast([[2.0, 5.0], [2.0, 5.0]], [a - 1e-6, a + 1e-3], 20.0)
    assert r2[0] == pytest.approx(math.sqrt(8.0), abs=1e-2)
    assert r2[1] > 9.0  # misses; hits the north wall far away
    with pytest.raises(ValueError, match="origins"):
        w.raycast([[1.0, 1.0]], [0.0, 1.0], 5.0)


def test_outlines_are_closed_and_follow_moving_obstacles() -> None:
    mover = {"shape": "circle", "center": [5.0, 5.0], "radius": 0.5, "velocity": [1.0, 0.0]}
    w = world([mover, {"shape": "polygon", "vertices": U_SHAPE, "height": 1.2}])
    outs = w.outlines()
    assert len(outs) == 2
    for o in outs:
        np.testing.assert_allclose(o[0], o[-1])
    np.testing.assert_allclose(outs[1][:-1].mean(axis=0), [10.0, 5.0], atol=1.0)
    assert w.obstacle_height(0) == 0.5 and w.obstacle_height(1) == 1.2
    w.step(1.0, [0.0, 0.0])
    moved = w.outlines()[0]
    np.testing.assert_allclose(moved[:-1].mean(axis=0), [6.0, 5.0], atol=1e-9)


def test_bounce_reflects_off_the_box_sides() -> None:
    box = [[0.0, 0.0], [10.0, 4.0]]
    pos, vel = centre_at([8.0, 1.0], [1.0, 1.0], 3.0, box)  # x: 8 -> 10 -> 9; y: 1 -> 4 at t=3
    np.testing.assert_allclose(pos, [9.0, 4.0])
    np.testing.assert_allclose(vel, [-1.0, 1.0])
    pos, vel = centre_at([8.0, 1.0], [1.0, 1.0], 5.0, box)  # y: back to 2
    np.testing.assert_allclose(pos, [7.0, 2.0])
    np.testing.assert_allclose(vel, [-1.0, -1.0])
    pos, vel = centre_at([8.0, 1.0], [1.0, 1.0], 5.0 + 40.0, box)  # one full period later in both
    np.testing.assert_allclose(pos, [7.0, 2.0])
    pos, vel = centre_at([3.0, 2.0], [0.0, 0.5], 2.0, [[3.0, 0.0], [3.0, 4.0]])  # pinned x
    np.testing.assert_allclose(pos, [3.0, 3.0])
    np.testing.assert_allclose(vel, [0.0, 0.5])


def test_moving_obstacle_hits_the_parked_robot() -> None:
    mover = {"shape": "circle", "center": [6.0, 5.0], "radius": 0.5, "velocity": [-1.0, 0.0]}
    w = world([mover])
    for _ in range(40):
        w.step(0.1, [0.0, 0.0])
    assert w.collided
    # contact when the circle's left edge reaches the nose: 6 - 0.5 - t = 2.375
    assert w.collision_time == pytest.approx(6.0 - 0.5 - (2.0 + HALF_L), abs=0.011)
    assert w.min_clearance == 0.0


def test_ideal_obstacles_model_every_shape_with_velocities() -> None:
    w = world(
        [
            {"shape": "circle", "center": [5.0, 5.0], "radius": 1.0, "velocity": [0.5, 0.0]},
            {"shape": "superquadric", "center": [15.0, 5.0], "semi_axes": [1.0, 0.5], "exponents": [2, 3], "yaw": 0.4},
            {"shape": "polygon", "vertices": U_SHAPE},
        ]
    )
    w.step(2.0, [0.0, 0.0])
    obs = w.ideal_obstacles(include_walls=False)
    np.testing.assert_allclose(obs.centres[0], [6.0, 5.0])
    np.testing.assert_allclose(obs.velocities[0], [0.5, 0.0])
    np.testing.assert_allclose(obs.semi_axes[1], [1.0, 0.5])
    np.testing.assert_allclose(obs.exponents[1], [2.0, 3.0])
    assert obs.yaw[1] == pytest.approx(0.4)
    circles = shapely.buffer(shapely.points(obs.centres[2:]), obs.semi_axes[2:, 0], quad_segs=32)
    union = shapely.union_all(circles)
    assert union.buffer(1e-6).covers(shapely.Polygon(U_SHAPE))
    assert shapely.Polygon(U_SHAPE).buffer(0.05 + 1e-6).covers(union)
    # the pocket stays open in the model: its middle is outside every circle
    assert not union.contains(shapely.Point(10.0, 5.0))
    assert len(w.ideal_obstacles(include_walls=True)) == len(obs) + 4


def test_wall_obstacles_put_the_border_at_pseudo_distance_zero() -> None:
    from robotd.bench.world_obstacles import ideal_obstacles
    from robotd.planning.obstacles import min_pseudo_distance

    w = world()
    walls = ideal_obstacles(w)  # the twin's primitives as the planner's obstacles
    inside = np.array([[0.5, 5.0], [10.0, 0.5], [19.5, 9.5], [10.0, 5.0], [0.02, 0.02]])
    assert np.all(min_pseudo_distance(inside, walls) > 0.0)
    border = np.array([[0.0, 5.0], [10.0, 0.0], [20.0, 3.0], [5.0, 10.0]])
    np.testing.assert_allclose(min_pseudo_distance(border, walls), 0.0, atol=1e-5)
    outside = np.array([[-0.1, 5.0], [10.0, 10.1]])
    assert np.all(min_pseudo_distance(outside, walls) < 0.0)


def test_an_obstacle_added_mid_run_is_in_the_rays_the_outlines_and_the_physics() -> None:
    from firmware_sim.world.scenario import CircleSpec

    w = world()
    w.step(0.5, [0.0, 0.0])  # the skip-ahead of contact checks is primed on the empty field
    assert math.isinf(w.raycast(np.array([[2.5, 5.0]]), np.array([0.0]), 10.0)[0])  # the east wall: 17.5 m
    w.add_obstacle(CircleSpec(shape="circle", center=(4.0, 5.0), radius=0.3))
    assert w.raycast(np.array([[2.5, 5.0]]), np.array([0.0]), 10.0)[0] == pytest.approx(1.2, abs=1e-6)
    assert len(w.outlines()) == 1 and w.obstacle_count == 1
    assert w.clearance() == pytest.approx(4.0 - 0.3 - 2.0 - 0.5 * w.robot.length, abs=0.05)
    for _ in range(40):  # drive into it
        w.step(0.1, [0.5, 0.5])
    assert w.collided
