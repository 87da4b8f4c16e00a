"""Metrics of a run, on hand-computed trajectories."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robotd.bench import nav_metrics as m


def test_point_to_polyline() -> None:
    line = [[0.0, 0.0], [4.0, 0.0], [4.0, 3.0]]
    assert m.point_to_polyline([2.0, 1.0], line) == pytest.approx(1.0)
    assert m.point_to_polyline([5.0, 1.5], line) == pytest.approx(1.0)
    assert m.point_to_polyline([-3.0, 4.0], line) == pytest.approx(5.0)  # beyond the first vertex
    assert m.point_to_polyline([1.0, 1.0], [[0.0, 0.0]]) == pytest.approx(math.sqrt(2.0))
    assert m.point_to_polyline([1.0, 1.0], np.zeros((0, 2))) == math.inf


def test_control_error_is_rms_not_a_growing_sum() -> None:
    assert m.rms([0.1] * 10) == pytest.approx(0.1)
    assert m.rms([0.1] * 1000) == pytest.approx(0.1)
    assert m.rms([3.0, 4.0]) == pytest.approx(math.sqrt(12.5))
    assert m.rms([]) is None
    assert m.rms([math.inf]) is None


def test_smoothness_counts_wrapped_heading_changes_per_metre() -> None:
    yaw = [3.1, -3.1, 3.1]  # two small turns across ±π, 0.083 rad each
    step = 2 * math.pi - 6.2
    assert m.cumulative_turn(yaw) == pytest.approx(2 * step)
    quarter = np.linspace(0.0, math.pi / 2, 50)  # a quarter circle of radius 2: π/2 over π m
    assert m.smoothness(quarter, math.pi) == pytest.approx(0.5)
    assert m.smoothness([0.0, 1.0], 0.0) is None


def test_turn_in_place_only_counts_slow_steps() -> None:
    yaw = [0.0, 0.5, 1.0, 1.2]
    v = [0.0, 0.0, 0.4, 0.4]
    assert m.turn_in_place(yaw, v) == pytest.approx(1.0)


def test_percentile_ignores_non_finite() -> None:
    assert m.percentile([1.0, 2.0, 3.0, math.nan], 50) == pytest.approx(2.0)
    assert m.percentile([], 99) is None
