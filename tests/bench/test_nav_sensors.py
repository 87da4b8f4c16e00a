import numpy as np
import shapely

from firmware_sim.world import World, parse_scenario
from robotd.bench import nav_sensors  # noqa: F401  (registers the mode)
from robotd.bench.nav_episode import PERCEPTION_MODES

SCENE = {
    "name": "one circle ahead",
    "world": {"width": 10.0, "height": 8.0},
    "start": {"x": 2.0, "y": 4.0, "yaw": 0.0},
    "goal": {"x": 9.0, "y": 4.0},
    "time_limit": 10.0,
    "obstacles": [{"shape": "circle", "center": [4.5, 4.2], "radius": 0.5}],
}


def test_sensors_mode_sees_the_obstacle_ahead_through_the_drivers():
    world = World(parse_scenario(SCENE), seed=0)
    observe = PERCEPTION_MODES["sensors"](world, 0)
    for _ in range(6):
        seen = observe(world)
        world.step(0.1, np.zeros(2))
    assert np.array_equal(seen.pose, world.robot_pose)
    found = seen.obstacles.subset(np.arange(len(seen.obstacles) - 4))  # the last four are the border walls
    # the circle 2.5 m ahead, seen by the camera and the front sonars, is found where it is
    err = np.hypot(*(found.center - [4.5, 4.2]).T)
    best = int(np.argmin(err))
    assert err[best] < 0.15 and abs(found.semi_axes[best, 0] - 0.5) < 0.2
    # nothing is made up: every circle lies on true geometry, up to an ultrasonic arc's width
    truth = shapely.union_all([shapely.Polygon(o) for o in world.outlines()] + [shapely.box(0, 0, 10, 8).exterior])
    for c, r in zip(found.center, found.semi_axes[:, 0], strict=True):
        assert truth.distance(shapely.Point(c)) - r < 0.6
