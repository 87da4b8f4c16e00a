"""Giving a controller the trail of a robot that drove to where a test starts."""

import math

import numpy as np

from robotd.planning.controller import Controller
from robotd.planning.obstacles import ObstacleSet
from robotd.planning.types import Observation


def arrive(ctl: Controller, start, heading: float, metres: float = 1.0) -> None:
    """Step the controller (no goal) with poses along the last `metres` of a straight approach to
    `start` in the direction `heading` [rad], the robot turned to start's yaw at the end: the trail
    the robot left on its way there."""
    start = np.asarray(start, dtype=float)
    direction = np.array([math.cos(heading), math.sin(heading)])
    for i, s in enumerate(np.arange(-metres, 1e-9, 0.05)):
        xy = start[:2] + s * direction
        ctl.step(Observation(0.1 * i, np.array([xy[0], xy[1], heading]), np.zeros(2), ObstacleSet.empty(), None))
