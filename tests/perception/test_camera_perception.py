"""Camera perception on rendered scenes with known obstacles: segmentation, IPM, circles."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
import shapely

from firmware_sim.camera.renderer import CameraRenderer, RenderParams, SceneView
from robotd.description import CameraModelParams
from robotd.perception.camera_model import CameraModel
from robotd.perception.camera_obstacles import CameraObstacleDetector, CameraPerceptionParams
from robotd.perception.clustering import fit_circles
from robotd.perception.floor_segmentation import FloorSegmentationParams, FloorSegmenter


def circle(c, r, n=64):
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.stack([c[0] + r * np.cos(a), c[1] + r * np.sin(a)], 1)


def jpeg(img, quality=85):
    return cv2.imdecode(cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality])[1], cv2.IMREAD_COLOR)


@pytest.fixture(scope="module")
def model():
    return CameraModel(CameraModelParams())


@pytest.fixture(scope="module")
def renderer(model):
    return CameraRenderer(model.params, RenderParams(), seed=7)


def detect(model, image, pose, **kw):
    return CameraObstacleDetector(model, CameraPerceptionParams(**kw)).detect(image, pose)


@pytest.mark.parametrize("distance", [1.0, 2.0, 3.0])
def test_contact_points_lie_on_the_obstacle_surface(model, renderer, distance):
    pose = np.array([4.0, 2.0, 0.4])
    r = 0.35
    cam_xy = model.camera_pose_world(pose)[1][:2]
    centre = cam_xy + (distance + r) * np.array([math.cos(0.5), math.sin(0.5)])
    img = jpeg(renderer.render(SceneView([circle(centre, r)], [0.6], pose)))
    det = detect(model, img, pose)
    assert det.reason == ""
    assert len(det.points) >= 10
    off_surface = np.abs(np.linalg.norm(det.points - centre, axis=1) - r)
    assert np.median(off_surface) < 0.02 * distance + 0.01
    assert off_surface.max() < 0.06 * distance + 0.03
    np.testing.assert_allclose(det.camera_xy, cam_xy)


def test_centre_within_a_decimetre_with_the_arc_fit(model, renderer):
    pose = np.array([1.0, 1.0, 0.0])
    truth = [((3.3, 1.9), 0.4), ((4.2, 0.2), 0.3), ((5.0, 1.5), 0.25)]
    outlines = [circle(c, r) for c, r in truth]
    img = jpeg(renderer.render(SceneView(outlines, [0.6, 0.6, 0.6], pose)))
    det = detect(model, img, pose)
    centres, radii = fit_circles(det.points, cluster_distance=0.25, max_circle_radius=1.0, viewpoint=det.camera_xy)
    for c, r in truth:
        d = np.linalg.norm(centres - np.asarray(c), axis=1)
        k = int(np.argmin(d))
        assert d[k] < 0.1, f"obstacle at {c}: nearest circle {centres[k]} r {radii[k]:.2f}"
        assert abs(radii[k] - r) < 0.1


def test_plain_textured_floor_gives_no_points(model, renderer):
    for yaw in (0.0, 1.0, 2.5):
        pose = np.array([7.0, 3.0, yaw])
        img = jpeg(renderer.render(SceneView([], [], pose)))
        det = detect(model, img, pose)
        assert len(det.points) == 0
        assert det.visible.shape[0] > 3


def test_walls_are_seen_where_they_stand(model, renderer):
    pose = np.array([5.0, 5.0, 0.0])  # facing the wall at x = 8 m, 3 m ahead of the robot
    img = jpeg(renderer.render(SceneView([], [], pose, (0.0, 0.0, 8.0, 10.0))))
    det = detect(model, img, pose)
    assert len(det.points) > 50
    np.testing.assert_allclose(det.points[:, 0], 8.0, atol=0.12)


def test_visible_polygon_is_the_free_floor(model, renderer):
    pose = np.array([0.0, 0.0, 0.0])
    centre = np.array([3.0, 0.0])
    img = jpeg(renderer.render(SceneView([circle(centre, 0.4)], [0.6], pose)))
    det = detect(model, img, pose)
    poly = shapely.Polygon(det.visible)
    assert poly.is_valid and poly.area > 5.0
    assert poly.contains(shapely.Point(1.5, 0.0))  # between the camera and the obstacle: seen free
    assert not poly.contains(shapely.Point(3.0, 0.0))  # the obstacle itself
    assert not poly.contains(shapely.Point(4.0, 0.0))  # hidden behind it
    assert poly.contains(shapely.Point(3.0, 2.0))  # beside it, in view
    assert not poly.contains(shapely.Point(-1.0, 0.0))  # behind the robot


def test_bad_frames_and_poses_are_reported_not_raised(model):
    detector = CameraObstacleDetector(model)
    assert "320" in detector.detect(np.zeros((10, 10, 3), np.uint8), np.zeros(3)).reason
    assert "uint8" in detector.detect(np.zeros((240, 320, 3), np.float32), np.zeros(3)).reason
    assert "finite" in detector.detect(np.zeros((240, 320, 3), np.uint8), np.array([0.0, np.nan, 0.0])).reason
    assert detector.detect(None, np.zeros(3)).reason  # type: ignore[arg-type]
    assert detector.counters["bad_frame"] == 3 and detector.counters["bad_pose"] == 1


def test_segmentation_keeps_the_floor_model_when_an_obstacle_fills_the_bottom(model, renderer):
    seg = FloorSegmenter(FloorSegmentationParams())
    pose = np.zeros(3)
    floor_img = jpeg(renderer.render(SceneView([], [], pose)))
    seg.segment(floor_img, 100)
    learned = seg.model.lab.copy()
    wall_ahead = np.array([[0.4, -3.0], [0.6, -3.0], [0.6, 3.0], [0.4, 3.0]])  # fills the view
    img = jpeg(renderer.render(SceneView([wall_ahead], [1.0], pose)))
    mask = seg.segment(img, 100)
    assert seg.model.held_frames == 1
    np.testing.assert_allclose(seg.model.lab, learned)
    assert mask[100:].mean() > 0.95


def test_floor_speckles_are_rare(model, renderer):
    seg = FloorSegmenter()
    first = int(model.horizon_row) + 2
    rates = []
    for x in np.linspace(1.0, 9.0, 5):
        img = jpeg(renderer.render(SceneView([], [], np.array([x, 0.3 * x, 0.2 * x]))))
        rates.append(seg.segment(img, first)[first:].mean())
    assert max(rates) < 0.002


def test_a_non_finite_camera_mount_is_refused() -> None:
    import math

    from robotd.perception.camera_model import CameraModel, CameraModelParams
    from robotd.perception.camera_obstacles import CameraObstacleDetector

    with pytest.raises(ValueError, match="finite"):
        CameraObstacleDetector(CameraModel(CameraModelParams(x=math.nan)))
