"""When is a goal reached: one rule for the daemon, the closed-loop benchmark and the tests.

Nav2 keeps its goal checker as its own part; so does this project. The rule: the distance from the
pose to the goal position is within the goal's tolerance [m], and, when the goal has a yaw, the
heading is within ``yaw_tolerance`` [rad] of it. Once reached, a goal stays reached (`GoalChecker`
latches per goal), so a robot braking to a stop a few centimetres past the radius does not
"un-reach" it. Which pose is checked is the caller's business: the daemon checks its odometry
estimate (what the robot knows), the benchmark the twin's ground truth (what happened).

Pure: no I/O, no clocks. Units: metres and radians; poses (x, y, yaw) in the frame of the goal
(odom = map for this project, REP-105).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
import numpy.typing as npt

from .types import Goal

Pose = Sequence[float] | npt.NDArray[np.float64]


class GoalStatus(StrEnum):
    """Where the robot is with respect to its goal."""

    NO_GOAL = "no_goal"
    APPROACHING = "approaching"  # farther than the tolerance
    ALIGNING = "aligning"  # within the tolerance, heading not yet within yaw_tolerance
    REACHED = "reached"


@dataclass(frozen=True)
class GoalCheck:
    """One check: status, distance to the goal position [m], heading error [rad] (None: no goal yaw)."""

    status: GoalStatus
    distance: float
    yaw_error: float | None

    @property
    def reached(self) -> bool:
        return self.status is GoalStatus.REACHED


def check_goal(pose: Pose, goal: Goal | None, yaw_tolerance: float) -> GoalCheck:
    """The rule, without memory. pose: (x, y, yaw); a non-finite pose never reaches anything."""
    if goal is None:
        return GoalCheck(GoalStatus.NO_GOAL, math.inf, None)
    x, y, yaw = (float(v) for v in pose[:3])
    distance = math.hypot(goal.x - x, goal.y - y)
    if not math.isfinite(distance):
        return GoalCheck(GoalStatus.APPROACHING, math.inf, None)
    yaw_error = None if goal.yaw is None else math.remainder(goal.yaw - yaw, math.tau)
    if distance > goal.tolerance:
        return GoalCheck(GoalStatus.APPROACHING, distance, yaw_error)
    if yaw_error is not None and not abs(yaw_error) <= yaw_tolerance:
        return GoalCheck(GoalStatus.ALIGNING, distance, yaw_error)
    return GoalCheck(GoalStatus.REACHED, distance, yaw_error)


class GoalChecker:
    """`check_goal` with a latch: once a goal is reached it stays reached until the goal changes.

    yaw_tolerance [rad]: how close the heading must be to a goal's yaw (goals without yaw ignore it).
    """

    def __init__(self, yaw_tolerance: float) -> None:
        if not (math.isfinite(yaw_tolerance) and yaw_tolerance > 0):
            raise ValueError(f"yaw_tolerance must be a finite angle > 0 rad, got {yaw_tolerance}")
        self.yaw_tolerance = yaw_tolerance
        self._goal: Goal | None = None
        self._reached = False

    def check(self, pose: Pose, goal: Goal | None) -> GoalCheck:
        if goal != self._goal:
            self._goal, self._reached = goal, False
        result = check_goal(pose, goal, self.yaw_tolerance)
        if self._reached and goal is not None:
            return GoalCheck(GoalStatus.REACHED, result.distance, result.yaw_error)
        self._reached = result.reached
        return result

    def reset(self) -> None:
        """Forget the latch (the same goal given again counts as new)."""
        self._goal, self._reached = None, False
