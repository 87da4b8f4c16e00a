"""The whole camera chain: twin renders -> MJPEG over HTTP on 127.0.0.1 -> hal.camera (FFmpeg)
-> floor contacts -> circles, against the known scene."""

from __future__ import annotations

import time

import numpy as np

from firmware_sim.camera.renderer import SceneView
from firmware_sim.camera.twin import CameraTwin, CameraTwinParams
from hal.camera import CameraConfig, CameraDriver
from robotd.perception.camera_model import CameraModel
from robotd.perception.camera_obstacles import CameraObstacleDetector
from robotd.perception.clustering import fit_circles

POSE = np.array([2.0, 3.0, 0.25])
CENTRE, RADIUS = np.array([5.2, 4.1]), 0.35


def scene() -> SceneView:
    a = np.linspace(0.0, 2 * np.pi, 64, endpoint=False)
    cyl = CENTRE + RADIUS * np.stack([np.cos(a), np.sin(a)], axis=1)
    return SceneView([cyl], [0.6], POSE, (0.0, 0.0, 12.0, 10.0))


def test_obstacle_found_through_the_stream():
    twin = CameraTwin(scene, CameraTwinParams(fps=12))
    twin.start()
    driver = CameraDriver(CameraConfig(source=twin.url, backend="ffmpeg"))
    driver.start()
    try:
        end = time.monotonic() + 20.0
        while driver.latest() is None and time.monotonic() < end:
            time.sleep(0.02)
        frame = driver.latest()
        assert frame is not None
        detector = CameraObstacleDetector(CameraModel(twin.params.camera))  # perception calibrated for the described camera
        det = detector.detect(frame.image, POSE)
        assert det.reason == ""
        centres, radii = fit_circles(det.points, cluster_distance=0.25, max_circle_radius=1.0,
                                     viewpoint=det.camera_xy)
        d = np.linalg.norm(centres - CENTRE, axis=1)
        k = int(np.argmin(d))
        assert d[k] < 0.1
        assert abs(radii[k] - RADIUS) < 0.1
    finally:
        assert driver.stop()
        twin.stop()


def test_resized_frames_on_the_stream_are_rejected_and_degrade_the_camera():
    """The twin's "resized" fault on the real HTTP stream: the driver delivers the half-size frames
    unscaled, perception rejects them, and the camera's health (what the stale-sensor policy and
    the sensor_degraded event read) says so; full-size frames make it trusted again."""
    from robotd.service.camera_worker import CameraWorker

    twin = CameraTwin(scene, CameraTwinParams(fps=12))
    twin.start()
    driver = CameraDriver(CameraConfig(source=twin.url, backend="ffmpeg"))
    detector = CameraObstacleDetector(CameraModel(twin.params.camera))
    worker = CameraWorker(driver, detector, lambda t: POSE)
    driver.start()
    worker.start()

    def wait(pred) -> bool:
        end = time.monotonic() + 20.0
        while not pred() and time.monotonic() < end:
            time.sleep(0.02)
        return bool(pred())

    try:
        assert wait(lambda: worker.counters["frames"] >= 3)
        assert driver.health.degraded_reason() is None
        twin.set_fault("resized")
        assert wait(lambda: driver.health.degraded_reason() is not None)
        reason = driver.health.degraded_reason() or ""
        assert "rejected" in reason and "(120, 160, 3)" in reason
        assert driver.health.state() == "degraded"
        twin.set_fault("none")
        assert wait(lambda: driver.health.degraded_reason() is None)
    finally:
        worker.stop()
        assert driver.stop()
        twin.stop()
