"""The robot's physical twin: true obstacle geometry, drive physics, scenarios, reference paths.

Frames and units: the world (map) frame, REP-103/105: metres, seconds, radians, yaw CCW from +x;
wheel speeds are rim speeds [m/s], [left, right].
"""

from .physics import PhysicsParams
from .primitives import Primitives, wall_primitives
from .scenario import Scenario, ScenarioError, load_scenario, parse_scenario, scenario_from_toml, shipped_scenario_names
from .world import World

__all__ = [
    "PhysicsParams",
    "Primitives",
    "Scenario",
    "ScenarioError",
    "World",
    "load_scenario",
    "parse_scenario",
    "scenario_from_toml",
    "shipped_scenario_names",
    "wall_primitives",
]
