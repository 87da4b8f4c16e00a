"""The twin's true obstacles (firmware_sim.world.Primitives) as the planner's ObstacleSet.

The twin describes its obstacles with plain arrays; this is the one place where they become
the planner's type, for the benchmarks' "ideal" perception (and the walls the "sensors" mode adds).
"""

from __future__ import annotations

from firmware_sim.world import Primitives, World, wall_primitives
from robotd.planning.obstacles import ObstacleSet


def obstacle_set(p: Primitives) -> ObstacleSet:
    """The same superquadrics (centres, semi-axes, exponents, yaw, velocities) as an ObstacleSet."""
    return ObstacleSet(p.centres, p.semi_axes, p.exponents, p.yaw, p.velocities)


def ideal_obstacles(world: World, include_walls: bool = True) -> ObstacleSet:
    """World.ideal_obstacles() as an ObstacleSet: the true obstacles now, walls included by default."""
    return obstacle_set(world.ideal_obstacles(include_walls))


def wall_obstacles(width: float, height: float) -> ObstacleSet:
    """The border of [0, width] x [0, height] as the planner sees it (firmware_sim.world.wall_primitives)."""
    return obstacle_set(wall_primitives(width, height))
