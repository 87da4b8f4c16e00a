"""Motion of obstacle centres: constant velocity, optionally bouncing inside a box.

A bouncing centre reflects off the box's sides (the velocity component normal to the side
flips). The position is computed in closed form for any time t (a triangle wave per axis), so the
world needs no per-step obstacle state and any time can be queried exactly.

Frame: the world (map) frame, metres and seconds.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def centre_at(
    start: ArrayLike, velocity: ArrayLike, t: float, box: ArrayLike | None = None
) -> tuple[FloatArray, FloatArray]:
    """Centre position (2,) [m] and velocity (2,) [m/s] at time t [s].

    start: (2,) centre at t = 0 [m]; velocity: (2,) at t = 0 [m/s]; box: optional
    [[xmin, ymin], [xmax, ymax]] the centre stays in, reflecting off its sides. A box side of zero
    length pins that coordinate (its velocity component is then 0).
    """
    c0 = np.asarray(start, dtype=float)
    v = np.asarray(velocity, dtype=float)
    free = c0 + v * t
    if box is None:
        return free, v.copy()
    b = np.asarray(box, dtype=float)
    lo, hi = b[0], b[1]
    span = hi - lo
    pos = np.empty(2)
    vel = np.empty(2)
    for k in range(2):  # two axes: not a hot loop
        if span[k] <= 0.0:
            pos[k], vel[k] = lo[k], 0.0
            continue
        u = np.mod(free[k] - lo[k], 2.0 * span[k])
        forward = u <= span[k]
        pos[k] = lo[k] + (u if forward else 2.0 * span[k] - u)
        vel[k] = v[k] if forward else -v[k]
    return pos, vel
