import numpy as np
import pytest

from robotd.planning import path as pathlib


def test_length_turning_and_arc_length():
    p = np.array([[0, 0], [3, 0], [3, 4]], dtype=float)
    assert pathlib.length(p) == pytest.approx(7.0)
    assert pathlib.arc_length(p) == pytest.approx([0, 3, 7])
    assert pathlib.turning(p) == pytest.approx(np.pi / 2)


def test_projection():
    p = pathlib.resample(np.array([[0, 0], [3, 0], [3, 4]], dtype=float), 0.1)
    pr = pathlib.project(np.array([[1.0, 0.5], [3.5, 2.0], [-1.0, 0.0]]), p)
    assert pr.s == pytest.approx([1.0, 5.0, 0.0], abs=1e-9)
    assert pr.distance == pytest.approx([0.5, 0.5, 1.0], abs=1e-9)
    assert pr.heading == pytest.approx([0.0, np.pi / 2, 0.0])


def test_point_at_and_resample():
    p = np.array([[0, 0], [3, 0], [3, 4]], dtype=float)
    assert pathlib.point_at(p, [1.5, 5.0, 99.0]) == pytest.approx(np.array([[1.5, 0], [3, 2], [3, 4]]))
    r = pathlib.resample(p, 0.5)
    assert r[0] == pytest.approx([0, 0]) and r[-1] == pytest.approx([3, 4])
    assert np.diff(pathlib.arc_length(r)) == pytest.approx(np.full(len(r) - 1, 0.5))


def test_bspline_basis_is_clamped_partition_of_unity():
    b = pathlib.bspline_basis(6, 50)
    assert b.sum(axis=1) == pytest.approx(np.ones(50))
    ctrl = np.array([[0, 0], [1, 2], [2, -1], [3, 3], [4, 0], [5, 5]], dtype=float)
    curve = b @ ctrl
    assert curve[0] == pytest.approx(ctrl[0]) and curve[-1] == pytest.approx(ctrl[-1])
    # inside the convex hull's bounding box
    assert np.all(curve.min(axis=0) >= ctrl.min(axis=0) - 1e-12)
    assert np.all(curve.max(axis=0) <= ctrl.max(axis=0) + 1e-12)
