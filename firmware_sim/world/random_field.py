"""Seeded random obstacle fields of a given density, always solvable.

A field is a 30 m x 30 m world (by default) from (2, 2) to (28, 28) with circles and superquadrics
(random sizes, exponents and yaws) placed uniformly, none within `keep_clear` metres of the start
or the goal. Density is either obstacles per 100 m^2 (`density`) or a fraction of the area covered
(`coverage`). A field whose reference path does not exist is redrawn from the same random stream,
so a seed always gives the same solvable field.

Spec strings (the benchmark's --scenario): "random:<seed>:<density>" (obstacles per 100 m^2) or
"random:<seed>:<percent>%" (area covered), e.g. "random:7:2.0" or "random:7:12%".
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import shapely

from .geometry import superquadric_outline
from .reference_path import reference_path
from .scenario import Scenario, ScenarioError, load_scenario, parse_scenario

MAX_ATTEMPTS = 50


def _draw_obstacle(rng: np.random.Generator, width: float, height: float) -> dict[str, Any]:
    cx, cy = float(rng.uniform(0.0, width)), float(rng.uniform(0.0, height))
    if rng.random() < 0.5:
        return {"shape": "circle", "center": [cx, cy], "radius": float(rng.uniform(0.3, 1.2))}
    return {
        "shape": "superquadric",
        "center": [cx, cy],
        "semi_axes": [float(rng.uniform(0.3, 1.5)), float(rng.uniform(0.3, 1.0))],
        "exponents": [float(rng.uniform(1.0, 3.0)), float(rng.uniform(1.0, 3.0))],
        "yaw": float(rng.uniform(-math.pi, math.pi)),
    }


def _footprint(ob: dict[str, Any]) -> shapely.Polygon:
    if ob["shape"] == "circle":
        return shapely.Point(ob["center"]).buffer(ob["radius"], quad_segs=16)
    return shapely.Polygon(superquadric_outline(ob["semi_axes"], ob["exponents"], ob["yaw"], 64) + np.asarray(ob["center"]))


def random_field(
    seed: int,
    density: float | None = None,
    coverage: float | None = None,
    width: float = 30.0,
    height: float = 30.0,
    keep_clear: float = 2.0,
    time_limit: float = 300.0,
) -> Scenario:
    """A solvable random field: `density` obstacles per 100 m^2, or `coverage` in [0, 0.5] of the area.

    Raises ScenarioError if no solvable field is found in MAX_ATTEMPTS draws (density too high).
    """
    if (density is None) == (coverage is None):
        raise ScenarioError("random field: give exactly one of density (per 100 m^2) or coverage (fraction)")
    if density is not None and not (0.0 <= density <= 20.0):
        raise ScenarioError(f"random field: density must be in [0, 20] obstacles per 100 m^2, got {density}")
    if coverage is not None and not (0.0 <= coverage <= 0.5):
        raise ScenarioError(f"random field: coverage must be a fraction in [0, 0.5], got {coverage}")
    rng = np.random.default_rng(seed)
    start, goal = (2.0, 2.0), (width - 2.0, height - 2.0)
    keep = shapely.union_all([shapely.Point(start).buffer(keep_clear), shapely.Point(goal).buffer(keep_clear)])
    area = width * height
    label = f"{density:g}" if density is not None else f"{100.0 * coverage:g}%"  # type: ignore[operator]
    for attempt in range(MAX_ATTEMPTS):
        obstacles: list[dict[str, Any]] = []
        shapes: list[shapely.Polygon] = []
        target = None if density is None else round(density * area / 100.0)
        for _ in range(10_000):
            if target is not None and len(obstacles) >= target:
                break
            if coverage is not None and shapes and shapely.union_all(shapes).area >= coverage * area:
                break
            if coverage is not None and coverage == 0.0:
                break
            ob = _draw_obstacle(rng, width, height)
            shp = _footprint(ob)
            if shp.intersects(keep):
                continue
            obstacles.append(ob)
            shapes.append(shp)
        data = {
            "name": f"random:{seed}:{label}",
            "description": f"random field, seed {seed}, {label} ({len(obstacles)} obstacles, draw {attempt + 1})",
            "world": {"width": width, "height": height},
            "start": {"x": start[0], "y": start[1], "yaw": math.atan2(goal[1] - start[1], goal[0] - start[0])},
            "goal": {"x": goal[0], "y": goal[1], "tolerance": 0.3},
            "time_limit": time_limit,
            "obstacles": obstacles,
        }
        scenario = parse_scenario(data, f"random:{seed}:{label}")
        if reference_path(scenario) is not None:
            return scenario
    raise ScenarioError(f"random field {label} seed {seed}: no solvable field in {MAX_ATTEMPTS} draws")


def parse_random_spec(spec: str) -> Scenario:
    """'random:<seed>:<density>' or 'random:<seed>:<percent>%' -> a random field."""
    parts = spec.split(":")
    if len(parts) != 3 or parts[0] != "random":
        raise ScenarioError(f"scenario {spec!r}: expected random:<seed>:<density> or random:<seed>:<percent>%")
    try:
        seed = int(parts[1])
        if parts[2].endswith("%"):
            return random_field(seed, coverage=float(parts[2][:-1]) / 100.0)
        return random_field(seed, density=float(parts[2]))
    except ValueError as err:
        if isinstance(err, ScenarioError):
            raise
        raise ScenarioError(
            f"scenario {spec!r}: seed must be an integer and density a number (or a percentage): {err}"
        ) from err


def resolve_scenario(spec: str) -> Scenario:
    """A shipped scenario name, a TOML path, or a random:<seed>:<density> spec."""
    if spec.startswith("random:"):
        return parse_random_spec(spec)
    return load_scenario(spec)
