"""Ultrasonic perception end to end in the simulated World: twin bytes -> the driver's parsing
code -> ranges -> pipeline -> obstacles, checked against the true geometry."""

from __future__ import annotations

import numpy as np
import shapely

from firmware_sim.ultrasonic_twin import UltrasonicTwin
from firmware_sim.world import World, parse_scenario
from hal.ultrasonic import UltrasonicConfig, UltrasonicDriver, paper_layout
from robotd.description import RobotParams
from robotd.perception.pipeline import PerceptionPipeline

SCENARIO = {
    "name": "ultrasonic-hall",
    "world": {"width": 10.0, "height": 4.0},
    "start": {"x": 2.0, "y": 2.0, "yaw": 0.0},
    "goal": {"x": 9.0, "y": 2.0},
    "time_limit": 30.0,
    "obstacles": [{"shape": "circle", "center": [5.0, 2.0], "radius": 0.5}],
}


def run_cycles(world: World, n: int, wheels: tuple[float, float] = (0.0, 0.0)) -> tuple[PerceptionPipeline, list]:
    sensors = paper_layout()
    twin = UltrasonicTwin(world, sensors, open_ptys=False, seed=3)
    drv = UltrasonicDriver(UltrasonicConfig(sensors=sensors))
    pp = PerceptionPipeline(sensors=sensors)
    outs = []
    for k in range(n):
        t = 0.1 * k
        for name, data in twin.frames().items():
            drv.ports[name].feed(data, now=t)
        outs.append(pp.update(t, world.robot_pose.copy(), drv.ranges(now=t)))
        world.step(0.1, np.array(wheels))
    return pp, outs


def test_static_hall_obstacles_cover_what_the_beams_hit() -> None:
    world = World(parse_scenario(SCENARIO))
    _pp, outs = run_cycles(world, 5)
    out = outs[-1]
    assert len(out) >= 3  # the circle ahead and both side walls
    assert np.all(out.velocity == 0.0)
    discs = shapely.union_all([shapely.Point(c).buffer(r) for c, r in zip(out.center, out.semi_axes[:, 0], strict=False)])
    # the true surface points the beams hit (the circle's face, both walls beside the robot) lie
    # within the safety margin the planner adds to every obstacle
    margin = RobotParams().safety_margin
    for x, y in [(5.0 - np.sqrt(0.25 - 0.01), 2.1), (5.0 - np.sqrt(0.25 - 0.01), 1.9), (2.0, 4.0), (2.0, 0.0)]:
        assert discs.buffer(margin).contains(shapely.Point(x, y)), (x, y)
    # nothing is reported in the free corridor between the robot and the circle
    corridor = shapely.box(2.6, 1.8, 4.2, 2.2)
    assert not discs.intersects(corridor)


def test_driving_towards_the_obstacle_keeps_it_static_and_ahead() -> None:
    world = World(parse_scenario(SCENARIO))
    _pp, outs = run_cycles(world, 30, wheels=(0.3, 0.3))
    out = outs[-1]
    ahead = out.center[:, 0] > world.robot_pose[0] + 0.375
    assert ahead.any()
    assert np.all(out.velocity == 0.0)
    face_x = 5.0 - np.sqrt(0.25 - 0.01)
    near = out.center[ahead][np.argmin(out.center[ahead, 0])]
    r = out.semi_axes[ahead][np.argmin(out.center[ahead, 0]), 0]
    # the reported circle reaches the true face (conservative), and not far past the robot's nose
    assert near[0] - r <= face_x + 1e-6
    assert near[0] - r >= world.robot_pose[0] + 0.375 - 0.3
