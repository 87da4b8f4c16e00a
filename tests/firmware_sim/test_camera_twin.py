"""The camera twin: what the renderer draws, and the MJPEG server over real HTTP on 127.0.0.1."""

from __future__ import annotations

import http.client
import math
import urllib.error
import urllib.request

import cv2
import numpy as np
import pytest

from firmware_sim.camera.mjpeg import MjpegServer
from firmware_sim.camera.renderer import CameraRenderer, RenderParams, SceneView
from firmware_sim.camera.twin import CameraTwin, CameraTwinParams, view_of
from robotd.description import CameraModelParams
from robotd.perception.camera_model import CameraModel

RED = (30, 30, 220)
GREEN = (40, 200, 40)


def box(x0, y0, x1, y1):
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)


#: where things should appear, by an independent implementation: perception's calibrated model
#: of the same described camera (cv2's distortion), not the twin's own optics
EXPECTED = CameraModel(CameraModelParams())


@pytest.fixture(scope="module")
def renderer():
    return CameraRenderer(CameraModelParams(), RenderParams(noise_sigma=0.0))


def render(renderer, outlines, heights, pose=(0.0, 0.0, 0.0), bounds=None, colours=None):
    view = SceneView(outlines, heights, np.asarray(pose, dtype=np.float64), bounds, colours)
    return renderer.render(view, noise=False)


def colour_at(img, uv):
    u, v = round(uv[0]), round(uv[1])
    return img[v, u].astype(float)


def close_to(c, ref, tol=40.0):
    return float(np.abs(np.asarray(c, float) - np.asarray(ref, float)).max()) < tol


def test_obstacle_appears_where_the_model_projects_it(renderer):
    m = EXPECTED
    ob = box(3.0, -0.3, 3.6, 0.3)  # a 0.6 m box, front face at x = 3 m, 0.8 m tall
    img = render(renderer, [ob], [0.8], colours=[RED])
    # the front face's corners and centre projected with the same model
    corners = np.array([[3.0, -0.3, 0.0], [3.0, 0.3, 0.0], [3.0, 0.3, 0.8], [3.0, -0.3, 0.8]])
    _uv, inside = m.project(corners)
    assert inside.all()
    centre_uv, _ = m.project(np.array([[3.0, 0.0, 0.4]]))
    assert close_to(colour_at(img, centre_uv[0]), RED, tol=60)
    # just outside the face: floor below the bottom edge, left and right of the sides
    below, _ = m.project(np.array([[2.7, 0.0, 0.0]]))
    left, _ = m.project(np.array([[3.0, 0.55, 0.2]]))
    right, _ = m.project(np.array([[3.0, -0.55, 0.2]]))
    floor = np.asarray(renderer.params.floor_bgr, float)
    for p in (below[0], left[0], right[0]):
        assert close_to(colour_at(img, p), floor, tol=40)
    # the face's bottom edge row, column by column, matches the projection to a fraction of a pixel
    u_mid = round(centre_uv[0, 0])
    col = img[:, u_mid].astype(float)
    red_rows = np.flatnonzero(np.abs(col - np.asarray(RED, float)).max(axis=1) < 60)
    bottom_uv, _ = m.project(np.array([[3.0, 0.0, 0.0]]))
    assert abs((red_rows.max() + 0.5) - bottom_uv[0, 1]) < 1.0


def test_nothing_is_visible_when_facing_away(renderer):
    ob = box(3.0, -0.3, 3.6, 0.3)
    empty_away = render(renderer, [], [], pose=(0.0, 0.0, math.pi))
    with_obstacle_behind = render(renderer, [ob], [0.8], pose=(0.0, 0.0, math.pi))
    assert np.array_equal(empty_away, with_obstacle_behind)
    facing = render(renderer, [ob], [0.8], pose=(0.0, 0.0, 0.0))
    assert not np.array_equal(render(renderer, [], [], pose=(0.0, 0.0, 0.0)), facing)


def test_near_obstacle_hides_the_far_one(renderer):
    m = EXPECTED
    far = box(5.0, -1.0, 5.4, 1.0)
    near = box(2.0, -0.2, 2.3, 0.2)
    for outlines, colours in (([far, near], [GREEN, RED]), ([near, far], [RED, GREEN])):
        img = render(renderer, outlines, [1.5, 0.8], colours=colours)
        uv, _ = m.project(np.array([[2.0, 0.0, 0.3]]))
        assert close_to(colour_at(img, uv[0]), RED, tol=60)
        uv_far, _ = m.project(np.array([[5.0, 0.8, 0.3]]))
        assert close_to(colour_at(img, uv_far[0]), GREEN, tol=60)


def test_long_face_passing_the_camera_is_clipped_and_ordered(renderer):
    """A long thin obstacle along the robot's left (from behind the camera to 8 m ahead) with a
    box in front of part of it: the near-plane clip keeps the face, and the pairwise order puts
    the box in front although the long face has the nearer closest point."""
    m = EXPECTED
    long_wall = box(-3.0, 1.2, 8.0, 1.3)
    post = box(4.0, 0.7, 4.3, 1.0)
    img = render(renderer, [long_wall, post], [0.6, 0.6], colours=[GREEN, RED])
    assert renderer.stats.faces_drawn >= 2 and renderer.stats.order_cycles == 0
    uv_wall, inside = m.project(np.array([[2.0, 1.2, 0.3]]))
    assert inside[0] and close_to(colour_at(img, uv_wall[0]), GREEN, tol=60)
    uv_post, _ = m.project(np.array([[4.0, 0.95, 0.3]]))
    assert close_to(colour_at(img, uv_post[0]), RED, tol=60)


def test_walls_and_sky(renderer):
    img = render(renderer, [], [], pose=(5.0, 5.0, 0.0), bounds=(0.0, 0.0, 10.0, 10.0))
    m = EXPECTED
    uv, _ = m.project(np.array([[10.0 - 5.0 - 0.0, 0.0, 0.5]]))  # the wall at x = 10 m ahead
    assert close_to(colour_at(img, uv[0]), renderer.params.wall_bgr, tol=60)
    assert close_to(img[0, m.width // 2], renderer.params.sky_bgr, tol=10)


def test_bad_outlines_are_skipped_and_counted(renderer):
    bad = [np.array([[np.nan, 0.0], [1.0, 1.0], [2.0, 0.0]]), np.array([[1.0, 1.0], [2.0, 2.0]]), box(3, 0, 4, 1)]
    img = render(renderer, bad, [0.5, 0.5, -1.0])
    assert renderer.stats.bad_outlines == 3
    assert img.shape == (240, 320, 3)


# --- MJPEG over HTTP on 127.0.0.1 ---------------------------------------------------------------

@pytest.fixture
def server():
    srv = MjpegServer()
    srv.start()
    yield srv
    srv.stop()


def jpeg_of(value: int) -> bytes:
    return cv2.imencode(".jpg", np.full((24, 32, 3), value, np.uint8))[1].tobytes()


def test_snapshot_and_stream_headers(server):
    server.publish(jpeg_of(77))
    with urllib.request.urlopen(f"http://127.0.0.1:{server.port}/snapshot.jpg", timeout=5) as r:
        img = cv2.imdecode(np.frombuffer(r.read(), np.uint8), cv2.IMREAD_COLOR)
    assert img.shape == (24, 32, 3) and abs(int(img[0, 0, 0]) - 77) <= 2
    conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=5)
    conn.request("GET", "/stream")
    resp = conn.getresponse()
    assert resp.status == 200
    assert resp.getheader("Content-Type") == "multipart/x-mixed-replace; boundary=frame"
    server.publish(jpeg_of(10))
    assert resp.readline() == b"--frame\r\n"
    assert resp.readline() == b"Content-Type: image/jpeg\r\n"
    length = int(resp.readline().split(b":")[1])
    assert resp.readline() == b"\r\n"
    part = resp.read(length)
    assert part[:2] == b"\xff\xd8" and part[-2:] == b"\xff\xd9"
    conn.close()


def test_lost_stream_refuses_and_unknown_paths_404(server):
    server.publish(jpeg_of(1))
    with pytest.raises(urllib.error.HTTPError) as e404:
        urllib.request.urlopen(f"http://127.0.0.1:{server.port}/nope", timeout=5)
    assert e404.value.code == 404
    server.set_fault("lost")
    with pytest.raises(urllib.error.HTTPError) as e503:
        urllib.request.urlopen(f"http://127.0.0.1:{server.port}/stream", timeout=5)
    assert e503.value.code == 503
    server.set_fault("none")
    with urllib.request.urlopen(f"http://127.0.0.1:{server.port}/snapshot.jpg", timeout=5) as r:
        assert r.status == 200


def test_frozen_stream_repeats_the_frame(server):
    server.publish(jpeg_of(1))
    server.set_fault("frozen")
    server.publish(jpeg_of(200))
    frame, _ = server.current()
    assert frame == jpeg_of(1)
    server.set_fault("none")
    assert server.current()[0] == jpeg_of(200)


def test_twin_serves_rendered_frames_and_stops_twice():
    twin = CameraTwin(lambda: SceneView([box(2.0, -0.3, 2.5, 0.3)], [0.5], np.zeros(3)),
                      CameraTwinParams(fps=15))
    twin.start()
    twin.start()  # idempotent
    try:
        assert twin.url.startswith("http://127.0.0.1:")
        with urllib.request.urlopen(f"http://127.0.0.1:{twin.port}/snapshot.jpg", timeout=5) as r:
            img = cv2.imdecode(np.frombuffer(r.read(), np.uint8), cv2.IMREAD_COLOR)
        assert img.shape == (240, 320, 3)
        assert twin.counters["frames"] >= 1 and twin.counters["render_errors"] == 0
    finally:
        twin.stop()
        twin.stop()


def test_broken_scene_is_counted_not_fatal():
    def broken() -> SceneView:
        raise RuntimeError("world exploded")

    twin = CameraTwin(broken)
    img = twin.render_once()
    assert img.shape == (240, 320, 3)
    assert twin.counters["render_errors"] == 1


def test_resized_fault_renders_half_size_frames():
    twin = CameraTwin(lambda: SceneView([box(2.0, -0.3, 2.5, 0.3)], [0.5], np.zeros(3)))
    twin.set_fault("resized")
    img = twin.render_once()
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8
    assert twin.counters["render_errors"] == 0 and img.any()  # rendered, not the black error frame


class TinyWorld:
    """The protocol the twin types against: outlines(), obstacle_height(i), robot_pose, bounds."""

    def __init__(self):
        self.robot_pose = np.array([1.0, 1.0, 0.0])
        self.width, self.height = 8.0, 6.0

    def outlines(self):
        return [box(3.0, 0.7, 3.5, 1.3)]

    def obstacle_height(self, i):
        return 0.5


def test_view_of_a_world_like_scene():
    view = view_of(TinyWorld())
    assert view.bounds == (0.0, 0.0, 8.0, 6.0)
    assert view.heights == [0.5] and len(view.outlines) == 1
    np.testing.assert_allclose(view.pose, [1.0, 1.0, 0.0])


def test_real_world_obstacle_appears_where_the_model_says():
    from dataclasses import replace

    from firmware_sim.world import World, load_scenario

    world = World(load_scenario("env1"))
    view = view_of(world)
    assert view.bounds == (0.0, 0.0, world.width, world.height)
    assert len(view.outlines) == world.obstacle_count
    outline = view.outlines[0]
    centre = outline[:-1].mean(axis=0)
    radius = float(np.max(np.linalg.norm(outline - centre, axis=1)))
    # stand 3 m in front of obstacle 0's surface, facing it, wherever the scenario put the robot
    heading = 0.3
    cam = CameraModel(CameraModelParams())
    eye = centre - (radius + 3.0 + cam.t_base[0]) * np.array([np.cos(heading), np.sin(heading)])
    ren = CameraRenderer(cam.params, RenderParams(noise_sigma=0.0))
    img = ren.render(replace(view, pose=np.array([eye[0], eye[1], heading])), noise=False)
    h = 0.5 * world.obstacle_height(0)
    near_face = centre - radius * np.array([np.cos(heading), np.sin(heading)])
    uv, inside = cam.project(np.array([[*near_face, h]]), np.array([eye[0], eye[1], heading]))
    assert inside[0]
    obstacle = np.asarray(ren.params.obstacle_bgr, float)
    assert float(np.abs(colour_at(img, uv[0]) - obstacle).max()) < 60
