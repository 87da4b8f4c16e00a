"""The one goal rule (robotd.planning.goal_checker), shared by the daemon and the benchmark."""

from __future__ import annotations

import math

import pytest

from robotd.planning.goal_checker import GoalChecker, GoalStatus, check_goal
from robotd.planning.types import Goal


def test_distance_and_yaw() -> None:
    g = Goal(5.0, 2.0, None, 0.3)
    assert check_goal((5.2, 2.1, 3.0), g, 0.2).status is GoalStatus.REACHED
    far = check_goal((4.0, 2.0, 0.0), g, 0.2)
    assert far.status is GoalStatus.APPROACHING and far.distance == pytest.approx(1.0)
    yawed = Goal(5.0, 2.0, math.pi / 2, 0.3)
    assert check_goal((5.0, 2.0, 0.0), yawed, 0.2).status is GoalStatus.ALIGNING
    ok = check_goal((5.0, 2.0, math.pi / 2 + 0.1 - 2 * math.pi), yawed, 0.2)  # wrapped heading
    assert ok.reached and ok.yaw_error == pytest.approx(-0.1)
    assert check_goal((0.0, 0.0, 0.0), None, 0.2).status is GoalStatus.NO_GOAL
    assert not check_goal((math.nan, 2.0, 0.0), g, 0.2).reached


def test_the_checker_latches_per_goal() -> None:
    c = GoalChecker(0.2)
    g = Goal(5.0, 2.0, None, 0.3)
    assert not c.check((4.0, 2.0, 0.0), g).reached
    assert c.check((4.9, 2.0, 0.0), g).reached
    assert c.check((5.5, 2.0, 0.0), g).reached  # braked a little past the radius: still reached
    g2 = Goal(8.0, 2.0, None, 0.3)
    assert not c.check((5.5, 2.0, 0.0), g2).reached  # a new goal starts over
    with pytest.raises(ValueError):
        GoalChecker(math.inf)
