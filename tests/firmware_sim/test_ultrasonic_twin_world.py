"""The ultrasonic twin in the real simulated World (firmware_sim.world)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_sim.ultrasonic_twin import UltrasonicTwin
from firmware_sim.world import World, parse_scenario
from hal.ultrasonic import FrameParser, paper_layout

# A 10 m x 4 m hall, the robot at (2, 2) facing +x, a 0.5 m circle centred at (5, 2).
SCENARIO = {
    "name": "ultrasonic-hall",
    "world": {"width": 10.0, "height": 4.0},
    "start": {"x": 2.0, "y": 2.0, "yaw": 0.0},
    "goal": {"x": 9.0, "y": 2.0},
    "time_limit": 30.0,
    "obstacles": [{"shape": "circle", "center": [5.0, 2.0], "radius": 0.5}],
}
# Front sensors at (2.375, 2 +- 0.1), cones [0, 30] and [-30, 0] degrees: the nearest echo is
# along the 0-degree edge ray at y = 2 +- 0.1, which meets the circle at x = 5 - sqrt(0.25 - 0.01).
FRONT = 5.0 - math.sqrt(0.25 - 0.01) - 2.375
SIDE = 1.8  # side sensors at y = 2 +- 0.2, walls at y = 0 and y = 4


def test_ranges_in_the_world() -> None:
    world = World(parse_scenario(SCENARIO))
    twin = UltrasonicTwin(world, paper_layout(), open_ptys=False)
    assert twin.true_ranges() == pytest.approx([FRONT, FRONT, SIDE, SIDE])


def test_frames_follow_the_robot_as_it_drives() -> None:
    world = World(parse_scenario(SCENARIO))
    twin = UltrasonicTwin(world, paper_layout(), open_ptys=False, seed=0)
    parser = FrameParser()
    first = parser.feed(twin.frames()["front_left"])
    for _ in range(20):
        world.step(0.1, np.array([0.3, 0.3]))  # straight ahead
    travelled = world.robot_pose[0] - 2.0
    assert travelled > 0.2
    later = parser.feed(twin.frames()["front_left"])
    assert first[0] == pytest.approx(1000 * FRONT, abs=11)
    # still along +x and centred in y (within the drive's disturbance), the echo is nearer
    assert later[0] == pytest.approx(1000 * (FRONT - travelled), abs=30)
