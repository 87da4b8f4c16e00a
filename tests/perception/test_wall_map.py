from __future__ import annotations

import numpy as np
import pytest

from robotd.perception.wall_map import WallMap, WallMapParams, fit_rectangles
from robotd.planning.obstacles import min_pseudo_distance


def wall_points(a: tuple[float, float], b: tuple[float, float], step: float = 0.03) -> np.ndarray:
    n = int(np.hypot(b[0] - a[0], b[1] - a[1]) / step) + 1
    return np.linspace(a, b, n)


def test_an_l_shaped_wall_becomes_thin_rectangles_that_cover_it_and_keep_its_free_side_free() -> None:
    centres, half, _yaw = fit_rectangles(np.vstack([wall_points((0, 0), (4, 0)), wall_points((4, 0), (4, 3))]),
                                         0.25, 0.3, 0.04)
    assert 2 <= centres.shape[0] <= 8
    assert np.all(2 * half[:, 1] <= 0.3 + 1e-9)
    m = WallMap(WallMapParams())
    for _ in range(2):
        out = m.update(np.vstack([wall_points((0, 0), (4, 0)), wall_points((4, 0), (4, 3))]), None)
    assert 2 <= len(out) <= 12  # fitted per 2 m tile
    on_wall = np.vstack([wall_points((0.05, 0.0), (3.95, 0.0), 0.2), wall_points((4.0, 0.05), (4.0, 2.95), 0.2)])
    assert np.all(min_pseudo_distance(on_wall, out) <= 0.0)
    # 0.1 m off the wall's face (inside the L) is outside every rectangle: a circle fitted to a
    # piece of this wall (radius up to 0.8 m) would hold it
    beside = np.vstack([wall_points((0.5, 0.1), (3.5, 0.1), 0.2), wall_points((3.9, 0.5), (3.9, 2.5), 0.2)])
    assert np.all(min_pseudo_distance(beside, out) > 0.0)


def test_a_wall_needs_two_cycles_and_stays_when_out_of_view() -> None:
    m = WallMap(WallMapParams())
    pts = wall_points((0, 1), (3, 1))
    assert len(m.update(pts, None)) == 0
    assert len(m.update(pts, None)) >= 1
    for _ in range(50):  # seen nowhere: remembered
        out = m.update(np.zeros((0, 2)), None)
    assert len(out) >= 1 and np.all(min_pseudo_distance(np.array([[1.5, 1.0]]), out) <= 0)


@pytest.mark.parametrize("carve", [True, False])
def test_cells_the_camera_sees_free_again_are_forgotten(carve: bool) -> None:
    # an obstacle that stood in a cell for a while and left: the free floor seen over it frees it
    m = WallMap(WallMapParams())
    pts = wall_points((2, -0.5), (2, 0.5))
    for _ in range(5):
        m.update(pts, None)
    assert len(m.obstacles()) >= 1
    free = np.array([[0.0, -2.0], [4.0, -2.0], [4.0, 2.0], [0.0, 2.0]])
    for _ in range(20):
        out = m.update(np.zeros((0, 2)), free if carve else None)
    assert (len(out) == 0) == carve


def test_contacts_on_the_free_polygons_border_are_not_carved() -> None:
    # the camera's free polygon ends at the wall it sees: the wall's own cells stay
    m = WallMap(WallMapParams())
    pts = wall_points((2, -1), (2, 1))
    free = np.array([[0.0, -1.0], [2.0, -1.0], [2.0, 1.0], [0.0, 1.0]])
    for _ in range(10):
        out = m.update(pts, free)
    assert len(out) >= 1 and np.all(min_pseudo_distance(np.array([[2.0, 0.0]]), out) <= 0)


def test_bad_rows_are_dropped_and_the_cell_count_is_bounded() -> None:
    m = WallMap(WallMapParams(max_cells=100))
    m.update(np.array([[np.nan, 1.0], [np.inf, 0.0], [1.0, 1.0]]), np.array([[np.nan, 0.0], [1, 1], [2, 2]]))
    assert len(m) == 1
    m.update(np.random.default_rng(0).uniform(-50, 50, (1000, 2)), None)
    assert len(m) == 100 and m.stats["dropped_cells"] > 0


@pytest.mark.parametrize("walls", [True, False])
def test_a_corridor_seen_by_the_camera_stays_open_with_the_wall_map(walls: bool) -> None:
    # a 2.2 m corridor rendered and detected as the camera sees it: with the wall map its walls are
    # thin rectangles on their faces; as the circles of a split cluster they bulge into the middle
    import cv2

    from firmware_sim.camera.renderer import CameraRenderer, RenderParams, SceneView
    from robotd.description import CameraModelParams
    from robotd.perception.camera_model import CameraModel
    from robotd.perception.camera_obstacles import CameraObstacleDetector, CameraPerceptionParams
    from robotd.perception.pipeline import PerceptionParams, PerceptionPipeline

    model = CameraModel(CameraModelParams())
    renderer = CameraRenderer(model.params, RenderParams(), seed=7)
    detector = CameraObstacleDetector(model, CameraPerceptionParams())
    left = np.array([[0.0, 2.2], [12.0, 2.2], [12.0, 2.4], [0.0, 2.4]])
    right = np.array([[0.0, -0.2], [12.0, -0.2], [12.0, 0.0], [0.0, 0.0]])
    pp = PerceptionPipeline(PerceptionParams(walls=WallMapParams(enabled=walls)))
    out = None
    for k in range(12):
        pose = np.array([1.0 + 0.05 * k, 1.1, 0.15 * np.sin(k)])  # looking left and right along it
        img = renderer.render(SceneView([left, right], [1.0, 1.0], pose))
        img = cv2.imdecode(cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 85])[1], cv2.IMREAD_COLOR)
        out = pp.update_with_detection(0.1 * k, pose, None, detector.detect(img, pose))
    assert out is not None and len(out) > 0
    xs, ys = np.meshgrid(np.linspace(3.0, 6.0, 16), np.linspace(0.35, 1.85, 11))
    middle = np.stack([xs.ravel(), ys.ravel()], axis=1)
    blocked = float(np.mean(min_pseudo_distance(middle, out) <= 0.0))
    if walls:
        assert blocked == 0.0
        assert len(pp.walls.obstacles()) > 0
    else:
        assert blocked > 0.05


def test_a_pad_that_would_leave_gaps_between_cells_is_refused() -> None:
    with pytest.raises(ValueError, match="pad"):
        WallMapParams(resolution=0.2, pad=0.05)
    with pytest.raises(ValueError, match="max_thickness"):
        WallMapParams(pad=0.1, max_thickness=0.2)


@pytest.mark.parametrize("max_thickness", [None, 0.3])
def test_a_small_corner_is_not_one_diagonal_rectangle_that_bulges_into_the_free_side(max_thickness: float | None) -> None:
    # the cell means of a shelf's corner seen from outside: 0.2 m of each face (one 2 m tile may
    # hold no more of it). One rectangle along the diagonal would cover the free floor beyond
    # both faces; what the map reports stays within pad (and its rounded corners) of the contacts
    prm = WallMapParams() if max_thickness is None else WallMapParams(max_thickness=max_thickness)
    corner = np.array([[0.2, 0.0], [0.1, 0.0], [0.0, 0.0], [0.0, 0.1], [0.0, 0.2]])
    centres, half, yaw = fit_rectangles(corner, 2.5 * prm.resolution, prm.max_thickness, prm.pad)
    xs, ys = np.meshgrid(np.linspace(-0.3, 0.5, 81), np.linspace(-0.3, 0.5, 81))
    probe = np.stack([xs.ravel(), ys.ravel()], axis=1)
    far = np.min(np.linalg.norm(probe[:, None] - corner[None], axis=-1), axis=1) > prm.pad * np.sqrt(2) + 1e-3
    covered = np.zeros(len(probe), bool)
    for c, h, a in zip(centres, half, yaw, strict=True):
        local = (probe - c) @ np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        covered |= np.all(np.abs(local) <= h, axis=1)
    if max_thickness is None:
        assert not np.any(covered & far)
    else:  # the old 0.3 m: the corner is one diagonal rectangle (so this test can fail)
        assert len(centres) == 1 and np.any(covered & far)
