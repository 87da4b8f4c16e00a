"""What the twin's two axes drive: a small plant interface, and a first-order motor for tests.

Axis i of the plant is the twin's i-th node (`OdriveTwinConfig.node_ids[i]`). Units are the
ODrive's: motor turns and turns/s. The World adapter (`world_plant.WorldPlant`) implements the
same interface on the robot physics.
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt


@runtime_checkable
class AxisPlant(Protocol):
    """Two motor axes: velocity setpoints in, measured velocity and position out."""

    def set_setpoints(self, velocity: npt.NDArray[np.float64]) -> None:
        """(2,) velocity setpoints [motor turns/s] the controllers realise from now on."""

    def advance(self, dt: float) -> None:
        """Let dt seconds pass."""

    def velocities(self) -> npt.NDArray[np.float64]:
        """(2,) measured velocities [motor turns/s]."""

    def positions(self) -> npt.NDArray[np.float64]:
        """(2,) measured positions [motor turns], cumulative."""


class FirstOrderPlant:
    """Each axis follows its setpoint with a first-order lag of `time_constant` seconds,
    integrated exactly (any dt is fine); 0 means the velocity equals the setpoint."""

    def __init__(self, time_constant: float = 0.05) -> None:
        if not time_constant >= 0.0:
            raise ValueError(f"time_constant must be >= 0 s, got {time_constant}")
        self.time_constant = time_constant
        self._setpoint = np.zeros(2)
        self._velocity = np.zeros(2)
        self._position = np.zeros(2)

    def set_setpoints(self, velocity: npt.NDArray[np.float64]) -> None:
        self._setpoint = np.array(velocity, dtype=float).reshape(2)

    def advance(self, dt: float) -> None:
        if dt <= 0.0:
            return
        sp, v0 = self._setpoint, self._velocity
        if self.time_constant == 0.0:
            self._position = self._position + sp * dt
            self._velocity = sp.copy()
            return
        decay = math.exp(-dt / self.time_constant)
        self._position = self._position + sp * dt + (v0 - sp) * self.time_constant * (1.0 - decay)
        self._velocity = sp + (v0 - sp) * decay

    def velocities(self) -> npt.NDArray[np.float64]:
        return self._velocity.copy()

    def positions(self) -> npt.NDArray[np.float64]:
        return self._position.copy()
