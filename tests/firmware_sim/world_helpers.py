"""Small scenarios built in code for the world tests."""

from __future__ import annotations

from typing import Any

from firmware_sim.world import PhysicsParams, Scenario, World, parse_scenario


def scenario(obstacles: list[dict[str, Any]] | None = None, **top: Any) -> Scenario:
    data: dict[str, Any] = {
        "name": "test",
        "world": {"width": 20.0, "height": 10.0},
        "start": {"x": 2.0, "y": 5.0, "yaw": 0.0},
        "goal": {"x": 18.0, "y": 5.0},
        "time_limit": 60.0,
        "obstacles": obstacles or [],
    }
    data.update(top)
    return parse_scenario(data)


def quiet(**overrides: float) -> PhysicsParams:
    """Physics without the random disturbance and the rolling friction (responses to check by hand)."""
    values = {"disturbance_std": 0.0, "rolling_friction": 0.0, **overrides}
    return PhysicsParams(**values)


def world(obstacles: list[dict[str, Any]] | None = None, physics: PhysicsParams | None = None, **top: Any) -> World:
    return World(scenario(obstacles, **top), seed=0, physics=physics or quiet())
