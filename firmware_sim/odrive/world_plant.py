"""The twin's plant on the simulated robot: the World's two wheels behind the ODrive axes.

Typed against the World's API (firmware_sim.world): ``World.step(dt, wheel_setpoints)`` with (2,)
rim speeds [m/s] ordered [left, right], ``World.wheel_speeds`` -> (2,) rim speeds [m/s] and
``World.wheel_angles`` -> (2,) cumulative wheel angles [rad]. Plant axis 0 is the left wheel, axis 1
the right one (order the twin's node_ids [left, right]).

The motor <-> wheel conversion is the twin's own, from the simulated robot's numbers
(`firmware_sim.truth.RobotTruth`: gear ratio, motor mounting signs, the true wheel radius):

    wheel rate [rad/s] = sign * 2 pi * motor velocity [turns/s] / gear ratio
    rim speed  [m/s]   = wheel rate * true wheel radius
    motor position [turns] = sign * gear ratio * wheel angle [rad] / (2 pi)

so when the driver is configured with a wheel radius other than the true one, its commands and
its odometry are off exactly as on a real robot.
"""

from __future__ import annotations

import math
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from firmware_sim.truth import RobotTruth


class WheelWorld(Protocol):
    """What the adapter needs of firmware_sim.world.World."""

    def step(self, dt: float, wheel_setpoints: npt.NDArray[np.float64]) -> Any: ...

    @property
    def wheel_speeds(self) -> npt.NDArray[np.float64]: ...

    @property
    def wheel_angles(self) -> npt.NDArray[np.float64]: ...


class WorldPlant:
    """AxisPlant on a World.

    robot: the simulated robot (default: the World's own `robot`, which any world built by
    firmware_sim.world has). step_world: True -> `advance(dt)` steps the World with the realised
    setpoints (the twin's clock drives the physics); False -> the World is stepped elsewhere (a
    scenario runner), which reads `wheel_setpoints` [rim m/s]; `advance` then does nothing.
    """

    def __init__(self, world: WheelWorld, robot: RobotTruth | None = None, *, step_world: bool = True) -> None:
        self.world = world
        truth = robot if robot is not None else getattr(world, "robot", None)
        if not isinstance(truth, RobotTruth):
            raise TypeError("WorldPlant needs the simulated robot: pass robot=RobotTruth(...) or a World")
        self.robot = truth
        self.step_world = step_world
        self._signs = np.array(truth.motor_directions, dtype=float)
        self._rim_setpoints = np.zeros(2)

    @property
    def wheel_setpoints(self) -> npt.NDArray[np.float64]:
        """(2,) rim speed setpoints [m/s], [left, right], as the motor controllers realise them."""
        return self._rim_setpoints.copy()

    def set_setpoints(self, velocity: npt.NDArray[np.float64]) -> None:
        wheel_rate = self._signs * 2.0 * math.pi * np.asarray(velocity, dtype=float) / self.robot.gear_ratio
        self._rim_setpoints = wheel_rate * self.robot.wheel_radius

    def advance(self, dt: float) -> None:
        if self.step_world and dt > 0.0:
            self.world.step(dt, self._rim_setpoints.copy())

    def velocities(self) -> npt.NDArray[np.float64]:
        wheel_rate = np.asarray(self.world.wheel_speeds, dtype=float) / self.robot.wheel_radius
        return self._signs * self.robot.gear_ratio * wheel_rate / (2.0 * math.pi)

    def positions(self) -> npt.NDArray[np.float64]:
        angles = np.asarray(self.world.wheel_angles, dtype=float)
        return self._signs * self.robot.gear_ratio * angles / (2.0 * math.pi)
