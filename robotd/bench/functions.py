"""Standard test functions for the optimiser benchmark: (N, D) -> (N,), with their usual bounds."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def sphere(x: Array) -> Array:
    return (x**2).sum(axis=1)


def rastrigin(x: Array) -> Array:
    return (x**2 - 10.0 * np.cos(2.0 * np.pi * x)).sum(axis=1) + 10.0 * x.shape[1]


def ackley(x: Array) -> Array:
    d = x.shape[1]
    return (
        -20.0 * np.exp(-0.2 * np.sqrt((x**2).sum(axis=1) / d))
        - np.exp(np.cos(2.0 * np.pi * x).sum(axis=1) / d)
        + 20.0
        + np.e
    )


def rosenbrock(x: Array) -> Array:
    return (100.0 * (x[:, 1:] - x[:, :-1] ** 2) ** 2 + (x[:, :-1] - 1.0) ** 2).sum(axis=1)


def griewank(x: Array) -> Array:
    i = np.sqrt(np.arange(1, x.shape[1] + 1))
    return (x**2).sum(axis=1) / 4000.0 - np.prod(np.cos(x / i), axis=1) + 1.0


FUNCTIONS: dict[str, tuple[Callable[[Array], Array], float]] = {
    "sphere": (sphere, 100.0),
    "rastrigin": (rastrigin, 5.12),
    "ackley": (ackley, 32.0),
    "rosenbrock": (rosenbrock, 30.0),
    "griewank": (griewank, 600.0),
}
