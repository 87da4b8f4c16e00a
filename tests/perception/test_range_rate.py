"""Velocities for ultrasonic-only tracks: the motion-compensated range rate along the beam."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hal.ultrasonic import paper_layout
from robotd.perception.pipeline import PerceptionParams, PerceptionPipeline
from robotd.perception.tracker import ObstacleTracker

DT = 0.1
NONE = {"front_left": math.inf, "front_right": math.inf, "left": math.inf, "right": math.inf}


def pipeline(**kw: object) -> PerceptionPipeline:
    return PerceptionPipeline(PerceptionParams(**kw), sensors=paper_layout())


def test_a_crosser_approaching_the_left_sensor_gets_its_velocity() -> None:
    # the robot drives along +x at 0.5 m/s; an obstacle comes at the left side at 0.4 m/s
    pp = pipeline()
    for k in range(10):
        x = 0.5 * k * DT
        r = 2.5 - 0.4 * k * DT
        out = pp.update(k * DT, [x, 0.0, 0.0], {**NONE, "left": r})
    assert len(out) > 0
    vy = out.velocity[:, 1]
    assert np.all(vy == pytest.approx(-0.4, abs=0.08))  # towards the robot (the left sensor looks along +y)
    assert np.all(np.abs(out.velocity[:, 0]) < 0.05)


def test_a_wall_beside_a_moving_robot_stays_static() -> None:
    pp = pipeline()
    for k in range(15):
        out = pp.update(k * DT, [0.5 * k * DT, 0.0, 0.0], {**NONE, "left": 1.5 + 0.005 * (-1) ** k})
    assert len(out) > 0 and np.all(out.velocity == 0.0)


def test_driving_at_a_static_obstacle_gives_it_no_velocity() -> None:
    pp = pipeline()
    for k in range(15):
        x = 0.5 * k * DT
        # front_left looks 15 degrees left; an obstacle dead on its axis at 3 m from the start
        r = 3.0 - x * math.cos(math.radians(15.0))
        out = pp.update(k * DT, [x, 0.0, 0.0], {**NONE, "front_left": r})
    assert len(out) > 0 and np.all(out.velocity == 0.0)


def test_turning_in_place_towards_a_wall_gives_it_no_velocity() -> None:
    # turning at 1 rad/s sweeps front_left's cone along an oblique wall: its range falls by 0.05 m
    # a cycle without any motion of the wall or the robot (the slow drive in front of the disc of
    # the daemon's short field read walls as approaching at 0.4-1.8 m/s this way)
    pp = pipeline()
    for k in range(15):
        out = pp.update(k * DT, [0.0, 0.0, 1.0 * k * DT], {**NONE, "front_left": 2.0 - 0.05 * k})
    assert len(out) > 0 and np.all(out.velocity == 0.0)
    assert pp.stats["range_rate_hints"] == 0


def test_a_receding_surface_gives_no_hint() -> None:
    pp = pipeline()
    for k in range(10):
        out = pp.update(k * DT, [0.0, 0.0, 0.0], {**NONE, "left": 1.0 + 0.3 * k * DT})
    assert len(out) > 0 and np.all(out.velocity == 0.0)


def test_tracker_reports_a_hint_only_while_it_is_recent() -> None:
    tr = ObstacleTracker()
    hint = [[0.0, -0.4]]
    for k in range(3):
        out = tr.update(k * DT, [[0.0, 2.0]], [0.2], None, [False], hint)
    assert out.velocity[0] == pytest.approx([0.0, -0.4])
    for k in range(3, 16):  # detections without hints: the hint expires after hint_max_age
        out = tr.update(k * DT, [[0.0, 2.0]], [0.2], None, [False])
    assert np.all(out.velocity == 0.0)


def test_tracker_ignores_malformed_hints() -> None:
    tr = ObstacleTracker()
    for k in range(3):
        out = tr.update(k * DT, [[0.0, 2.0]], [0.2], None, [False], [[1.0, 2.0, 3.0]])
    assert tr.stats["bad_velocity_hints"] == 3
    assert np.all(out.velocity == 0.0)


def test_the_pieces_of_one_camera_cluster_share_a_hint() -> None:
    from robotd.perception.pipeline import _share_within

    hints = np.array([[np.nan, np.nan], [0.0, -0.3], [np.nan, np.nan], [np.nan, np.nan]])
    out = _share_within(hints, np.array([0, 0, 0, 1]))
    assert out[:3] == pytest.approx(np.tile([0.0, -0.3], (3, 1)))
    assert np.isnan(out[3]).all()
