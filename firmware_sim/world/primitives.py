"""The world's obstacles as analytic primitives: superquadrics (circles included), plain arrays.

A superquadric is ((x'/h1)^(2m) + (y'/h2)^(2n) = 1 in its own frame (centre, yaw); a circle of
radius r is h1 = h2 = r, m = n = 1. This is how the "ideal" perception mode hands the true
obstacles to a planner: numbers only, world frame (REP-103), metres, radians, m/s. The planner's
own obstacle type is built from these arrays on robotd's side.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Primitives:
    """K superquadrics: centres (K,2) [m], semi_axes (K,2) [m], exponents (K,2) (m, n), yaw (K,)
    [rad], velocities (K,2) [m/s]."""

    centres: FloatArray
    semi_axes: FloatArray
    exponents: FloatArray
    yaw: FloatArray
    velocities: FloatArray

    def __len__(self) -> int:
        return int(self.centres.shape[0])

    @staticmethod
    def empty() -> Primitives:
        z = np.zeros((0, 2))
        return Primitives(z, z.copy(), z.copy(), np.zeros(0), z.copy())

    @staticmethod
    def circles(centres: ArrayLike, radii: ArrayLike, velocities: ArrayLike | None = None) -> Primitives:
        c = np.asarray(centres, dtype=float).reshape(-1, 2)
        r = np.broadcast_to(np.asarray(radii, dtype=float), (len(c),))
        v = np.zeros_like(c) if velocities is None else np.asarray(velocities, dtype=float).reshape(-1, 2)
        return Primitives(c, np.stack([r, r], axis=1), np.ones_like(c), np.zeros(len(c)), v)

    @staticmethod
    def superquadrics(
        centres: ArrayLike, semi_axes: ArrayLike, exponents: ArrayLike, yaw: ArrayLike, velocities: ArrayLike | None = None
    ) -> Primitives:
        c = np.asarray(centres, dtype=float).reshape(-1, 2)
        k = len(c)
        v = np.zeros_like(c) if velocities is None else np.asarray(velocities, dtype=float).reshape(-1, 2)
        return Primitives(
            c,
            np.broadcast_to(np.asarray(semi_axes, dtype=float), (k, 2)).copy(),
            np.broadcast_to(np.asarray(exponents, dtype=float), (k, 2)).copy(),
            np.broadcast_to(np.asarray(yaw, dtype=float), (k,)).copy(),
            v,
        )

    @staticmethod
    def concat(parts: Sequence[Primitives]) -> Primitives:
        if not parts:
            return Primitives.empty()
        return Primitives(
            np.concatenate([p.centres for p in parts]),
            np.concatenate([p.semi_axes for p in parts]),
            np.concatenate([p.exponents for p in parts]),
            np.concatenate([p.yaw for p in parts]),
            np.concatenate([p.velocities for p in parts]),
        )


WALL_THICKNESS = 1.0  # [m] of the superquadric slabs that model the border
WALL_EXPONENT = 10.0  # along the wall: flat to within 1e-6 over the field's side


def wall_primitives(width: float, height: float) -> Primitives:
    """The border of [0, width] x [0, height] as four superquadric slabs just outside it.

    Each slab is |x'/L|^(2·10) + |y'/t|^2 <= 1 with L the full side length and t = WALL_THICKNESS,
    centred t outside the side: its inner face is flat over the whole side, and its pseudo distance
    across the wall behaves like a circle's (quadratic), so inflating it by r moves the face by r.
    """
    t = WALL_THICKNESS
    centres = [(0.5 * width, -t), (0.5 * width, height + t), (-t, 0.5 * height), (width + t, 0.5 * height)]
    semi = [(width, t), (width, t), (height, t), (height, t)]
    yaw = [0.0, 0.0, 0.5 * math.pi, 0.5 * math.pi]
    return Primitives.superquadrics(centres, semi, [(WALL_EXPONENT, 1.0)] * 4, yaw)
