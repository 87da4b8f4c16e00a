"""The camera model against hand-computed projections (pinhole, k1 = 0) and its own back-projection
(with the lens distortion too)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from robotd.description import CameraModelParams
from robotd.perception.camera_model import CameraModel, transform_points_to_world


def level_camera(**kw) -> CameraModel:
    base = dict(width=320, height=240, x=0.0, y=0.0, z=0.5, pitch_deg=0.0, yaw_deg=0.0, k1=0.0)
    base.update(kw)
    return CameraModel(CameraModelParams(**base))


def test_intrinsics_from_field_of_view():
    cam = level_camera()
    assert cam.fx == pytest.approx(160.0 / math.tan(math.radians(60.0)))  # 92.376 px
    assert cam.fy == pytest.approx(120.0 / math.tan(math.radians(45.0)))  # 120 px
    assert (cam.cx, cam.cy) == (159.5, 119.5)
    # the image edges are the field-of-view edges
    uv, inside = cam.project(np.array([[1.0, math.tan(math.radians(60.0)), 0.5]]))
    assert uv[0, 0] == pytest.approx(-0.5) and inside[0]


def test_hand_computed_projections_level_camera():
    cam = level_camera()
    pts = np.array(
        [
            [2.0, 0.0, 0.5],  # on the optical axis
            [2.0, -1.0, 0.5],  # 1 m to the right at 2 m: u = cx + fx / 2
            [2.0, 0.0, 0.0],  # on the floor at 2 m: 0.5 m below the axis, v = cy + fy / 4
            [2.0, 0.5, 1.0],  # left and up
        ]
    )
    uv, inside = cam.project(pts)
    fx, fy = cam.fx, cam.fy
    expected = np.array(
        [[159.5, 119.5], [159.5 + fx / 2, 119.5], [159.5, 119.5 + fy / 4], [159.5 - fx / 4, 119.5 - fy / 4]]
    )
    np.testing.assert_allclose(uv, expected, atol=1e-9)
    assert inside.all()


def test_pitch_and_horizon():
    cam = level_camera(pitch_deg=30.0)
    d = 0.5 / math.tan(math.radians(30.0))  # the floor point on the optical axis
    uv, _ = cam.project(np.array([[d, 0.0]]))
    np.testing.assert_allclose(uv[0], [159.5, 119.5], atol=1e-9)
    assert cam.horizon_row == pytest.approx(119.5 - 120.0 * math.tan(math.radians(30.0)))
    # a far floor point approaches the horizon from below
    uv_far, _ = cam.project(np.array([[1e4, 0.0]]))
    assert cam.horizon_row < uv_far[0, 1] < cam.horizon_row + 0.1


def test_yaw_mount_and_robot_pose():
    cam = level_camera(yaw_deg=90.0, x=0.3)
    uv, _inside = cam.project(np.array([[0.3, 2.0, 0.5]]))  # 2 m to the left of the camera
    np.testing.assert_allclose(uv[0], [159.5, 119.5], atol=1e-9)
    # robot at (1, 2) facing +y: the camera (yaw 0 on the mount) looks along world +y
    cam = level_camera(x=0.3)
    pose = np.array([1.0, 2.0, math.pi / 2])
    uv, _inside = cam.project(np.array([[1.0, 2.0 + 0.3 + 2.0, 0.5], [1.0 + 1.0, 2.3 + 2.0, 0.5]]), pose)  # +x is to its right
    np.testing.assert_allclose(uv, [[159.5, 119.5], [159.5 + cam.fx / 2, 119.5]], atol=1e-9)


def test_behind_the_camera_is_not_visible():
    cam = level_camera()
    uv, inside = cam.project(np.array([[-1.0, 0.0, 0.5], [0.0, 0.0, 0.5]]))
    assert not inside.any()
    assert np.isnan(uv).all()


def test_ground_round_trip_world_frame():
    cam = CameraModel()
    rng = np.random.default_rng(1)
    pose = np.array([12.0, -3.0, 0.7])
    base = np.stack([rng.uniform(0.6, 6.0, 200), rng.uniform(-2.0, 2.0, 200)], axis=1)
    world = transform_points_to_world(base, pose)
    uv, inside = cam.project(world, pose)
    assert inside.sum() > 100
    back, hits = cam.ground_points(uv[inside], pose)
    assert hits.all()
    np.testing.assert_allclose(back, world[inside], atol=1e-9)


def test_pixels_above_the_horizon_do_not_hit_the_floor():
    cam = CameraModel()
    v_h = cam.horizon_row
    uv = np.array([[10.0, v_h - 5.0], [300.0, 0.0], [160.0, v_h + 5.0]])
    xy, hits = cam.ground_points(uv)
    assert hits.tolist() == [False, False, True]
    assert np.isnan(xy[:2]).all() and np.isfinite(xy[2]).all()


def test_bottom_row_reaches_the_floor_just_ahead():
    cam = CameraModel(CameraModelParams(k1=0.0))  # default mount: x 0.25 m, z 0.45 m, pitch 20 deg, vfov 90 deg
    xy, hits = cam.ground_points(np.array([[cam.cx, cam.height - 0.5]]))
    assert hits[0]
    assert xy[0, 0] == pytest.approx(0.25 + 0.45 / math.tan(math.radians(65.0)))
    assert xy[0, 1] == pytest.approx(0.0, abs=1e-12)


def test_config_rejects_unknown_keys_and_blind_mounts():
    with pytest.raises(ValidationError, match="focal"):
        CameraModelParams(focal=3.0)
    with pytest.raises(ValidationError, match="must see the floor"):
        CameraModelParams(pitch_deg=-50.0)
    with pytest.raises(ValidationError):
        CameraModelParams(width=0)


def test_distortion_round_trip_and_the_bent_horizon():
    cam = CameraModel()  # the default lens: k1 = -0.02 (barrel)
    assert cam.distorted
    pts = np.array([[1.0, 0.0], [2.0, 1.5], [3.0, -2.5], [0.8, 0.6], [6.0, 0.0]])
    uv, inside = cam.project(pts)
    assert inside.all()
    back, hits = cam.ground_points(uv)
    assert hits.all()
    np.testing.assert_allclose(back, pts, atol=1e-6)
    # barrel distortion pulls an off-axis point towards the image centre
    pinhole = CameraModel(CameraModelParams(k1=0.0))
    uv_p, _ = pinhole.project(pts)
    assert abs(uv[2, 0] - cam.cx) < abs(uv_p[2, 0] - pinhole.cx) - 1.0
    # every pixel below the (bent) horizon sees the floor
    rows = np.arange(math.ceil(cam.horizon_row + 1e-6), cam.height)
    cols = np.arange(cam.width)
    grid = np.stack(np.meshgrid(cols, rows), axis=-1).reshape(-1, 2).astype(float)
    _, floor = cam.ground_points(grid, min_depression=1e-9)
    assert floor.all()
    _, above = cam.ground_points(np.array([[0.0, cam.horizon_row - 1.0], [cam.cx, cam.horizon_row - 4.0]]), min_depression=0.0)
    assert not above[1]
    assert cam.horizon_row > pinhole.horizon_row  # the horizon sags at the image edges


def test_points_beyond_the_lens_fold_do_not_project():
    cam = CameraModel()
    behind_the_fold = np.array([[0.3, 5.0, 0.45]])  # 86 deg off the optical axis
    uv, inside = cam.project(behind_the_fold)
    assert not inside[0] and np.isnan(uv).all()


def test_description_rejects_a_lens_that_folds_inside_the_image():
    with pytest.raises(ValidationError, match="folds over inside the image"):
        CameraModelParams(k1=-0.1)
    CameraModelParams(k1=-0.03)  # still invertible over the image
