"""Perception mode "sensors" of robotd-bench nav: the closed loop sees the world only through the
simulated sensors and the daemon's own parsing and perception code.

Every control period, in simulated time:
- the four ultrasonic twins ray-cast the World and emit A02YYUW bytes, which go through
  hal.ultrasonic's parser (UltrasonicPort.feed) exactly as bytes from a serial port would, its
  plausibility checks fed with the encoders' twist and perception's doubts, as the daemon does;
- the camera twin renders the robot's view, JPEG-encodes it as the MJPEG stream does, and the
  decoded frame goes through robotd.perception.camera_obstacles (floor segmentation, IPM);
- robotd.perception.pipeline fuses both into tracked circles; the map's border walls (known) are
  added as the daemon's workspace would.

The sensors, their rate, whether there is a camera and the perception parameters come from a
robot_setup.SensorSetup: by default the paper's robot at 10 Hz, with `--config` a daemon
configuration's.

The robot's pose is the true pose: localisation is outside what this mode measures (the daemon
itself runs on odometry).
"""

from __future__ import annotations

import cv2
import numpy as np

from firmware_sim.camera.renderer import CameraRenderer
from firmware_sim.camera.twin import view_of
from firmware_sim.ultrasonic_twin import UltrasonicTwin
from firmware_sim.world import World
from hal.ultrasonic import UltrasonicConfig, UltrasonicDriver
from robotd.perception.camera_model import CameraModel
from robotd.perception.camera_obstacles import CameraObstacleDetector
from robotd.perception.pipeline import PerceptionPipeline
from robotd.planning.kinematics import wheels_to_twist
from robotd.planning.obstacles import ObstacleSet

from .nav_episode import Perceived, Perception, register_perception
from .robot_setup import SensorSetup
from .world_obstacles import wall_obstacles

JPEG_QUALITY = 85  # as the camera twin's MJPEG stream


def sensors_perception(world: World, seed: int, setup: SensorSetup | None = None) -> Perception:
    """The "sensors" mode for one run; setup: the robot's sensors and perception parameters
    (robot_setup.SensorSetup; default: the paper's layout, the camera, 10 Hz sonars)."""
    setup = setup or SensorSetup()
    twin = UltrasonicTwin(world, setup.sensors, open_ptys=False, seed=seed, rate_hz=setup.ultrasonic_rate_hz)
    driver = UltrasonicDriver(UltrasonicConfig(sensors=setup.sensors))
    camera: tuple[CameraRenderer, CameraObstacleDetector] | None = None
    if setup.camera is not None:
        assert world.robot.camera is not None
        renderer = CameraRenderer(world.robot.camera, seed=seed)  # the simulated camera: the twin's own truth
        camera = renderer, CameraObstacleDetector(CameraModel(setup.camera), setup.camera_perception)
    pipeline = PerceptionPipeline(setup.perception, setup.sensors)
    walls = wall_obstacles(world.width, world.height)

    def observe(w: World) -> Perceived:
        speeds = w.encoder_speeds()
        v, omega = (float(x) for x in wheels_to_twist(speeds, 0.5 * w.robot.track_width))
        driver.motion(w.time, v, omega)  # as the daemon: the plausibility checks judge with the twist
        for name, data in twin.frames().items():
            driver.ports[name].feed(data, now=w.time)
        detection = None
        if camera is not None:
            renderer, detector = camera
            image = renderer.render(view_of(w))
            ok, jpeg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
            decoded = cv2.imdecode(jpeg, cv2.IMREAD_COLOR) if ok else None
            frame = image if decoded is None else np.asarray(decoded, dtype=np.uint8)  # as if the JPEG were lossless
            detection = detector.detect(frame, w.robot_pose)
        obstacles = pipeline.update_with_detection(w.time, w.robot_pose, driver.ranges(now=w.time), detection)
        driver.cross_check(pipeline.doubts)
        return Perceived(w.robot_pose, speeds, ObstacleSet.concat([obstacles, walls]))

    return observe


register_perception("sensors", sensors_perception)
