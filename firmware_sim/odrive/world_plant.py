"""The twin's plant on the simulated robot: the World's two wheels behind the ODrive axes.

Typed against the World's API (firmware_sim.world): ``World.step(dt, wheel_setpoints)`` with (2,)
rim speeds [m/s] ordered [left, right], ``World.wheel_speeds`` -> (2,) rim speeds [m/s] and
``World.wheel_angles`` -> (2,) cumulative wheel angles [rad]. Plant axis 0 is the left wheel, axis 1
the right one (order the twin's node_ids [left, right]); `WheelTransmission` (the driver's own
conversion: gear ratio, wheel radius, mirrored motors) maps motor turns <-> wheel SI.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from hal.motors.config import WheelTransmission


class WheelWorld(Protocol):
    """What the adapter needs of firmware_sim.world.World."""

    def step(self, dt: float, wheel_setpoints: npt.NDArray[np.float64]) -> Any: ...

    @property
    def wheel_speeds(self) -> npt.NDArray[np.float64]: ...

    @property
    def wheel_angles(self) -> npt.NDArray[np.float64]: ...


class WorldPlant:
    """AxisPlant on a World.

    step_world: True -> `advance(dt)` steps the World with the realised setpoints (the twin's
    clock drives the physics); False -> the World is stepped elsewhere (a scenario runner), which
    reads `wheel_setpoints` [rim m/s]; `advance` then does nothing.
    """

    def __init__(self, world: WheelWorld, transmission: WheelTransmission, *, step_world: bool = True) -> None:
        self.world = world
        self.transmission = transmission
        self.step_world = step_world
        self._rim_setpoints = np.zeros(2)

    @property
    def wheel_setpoints(self) -> npt.NDArray[np.float64]:
        """(2,) rim speed setpoints [m/s], [left, right], as the motor controllers realise them."""
        return self._rim_setpoints.copy()

    def set_setpoints(self, velocity: npt.NDArray[np.float64]) -> None:
        self._rim_setpoints = self.transmission.motor_to_rim_speed(velocity)

    def advance(self, dt: float) -> None:
        if self.step_world and dt > 0.0:
            self.world.step(dt, self._rim_setpoints.copy())

    def velocities(self) -> npt.NDArray[np.float64]:
        return self.transmission.rim_speed_to_motor(np.asarray(self.world.wheel_speeds, dtype=float))

    def positions(self) -> npt.NDArray[np.float64]:
        return self.transmission.wheel_angle_to_motor(np.asarray(self.world.wheel_angles, dtype=float))
