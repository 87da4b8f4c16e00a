"""Camera frames to floor detections on a worker thread, so the control loop never waits for them.

The worker takes each new frame from the camera driver (hal.camera: newest frame only), places
it with the robot pose at the frame's capture time (`pose_at(t_mono)`, odometry history), runs
the floor detection (robotd.perception.camera_obstacles, several ms per frame) and keeps the
newest result. The loop calls `take()` once per cycle: a detection it has not seen yet, or None
(no new frame: the perception pipeline then runs on the ultrasonic sensors alone that cycle).
Frames older than `max_age` when the worker gets to them are skipped and counted. Detections
are in the world (odom) frame, metres.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter
from collections.abc import Callable

import numpy as np

from hal.camera.driver import CameraDriver
from robotd.perception.camera_obstacles import CameraDetection, CameraObstacleDetector

log = logging.getLogger("robotd.camera")

PoseAt = Callable[[float], "np.ndarray | None"]


class CameraWorker:
    """One daemon thread: driver.latest() -> detector.detect(image, pose_at(t)) -> `take()`."""

    def __init__(
        self,
        driver: CameraDriver,
        detector: CameraObstacleDetector,
        pose_at: PoseAt,
        *,
        max_age: float = 1.0,
        poll: float = 0.01,
    ) -> None:
        self.driver = driver
        self.detector = detector
        self._pose_at = pose_at
        self.max_age = max_age
        self.poll = poll
        self.counters: Counter[str] = Counter()
        self.last_detect_ms = 0.0
        self._lock = threading.Lock()
        self._result: CameraDetection | None = None
        self._result_seq = 0
        self._taken_seq = 0
        self._snapshot: dict[str, int] = {}
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        if self._thread is not None:
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="camera-perception", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 0.5) -> None:
        self._stop.set()
        thread, self._thread = self._thread, None
        if thread is not None:
            thread.join(timeout)

    def take(self) -> CameraDetection | None:
        """The newest detection not taken before, or None."""
        with self._lock:
            if self._result_seq == self._taken_seq:
                return None
            self._taken_seq = self._result_seq
            return self._result

    def _run(self) -> None:
        seen = 0
        while not self._stop.is_set():
            frame = self.driver.latest()
            if frame is None or frame.seq == seen:
                self._stop.wait(self.poll)
                continue
            seen = frame.seq
            if time.monotonic() - frame.t_mono > self.max_age:
                self.counters["skipped_old"] += 1
                continue
            pose = self._pose_at(frame.t_mono)
            if pose is None:
                self.counters["no_pose"] += 1
                continue
            t0 = time.perf_counter()
            try:
                detection = self.detector.detect(frame.image, pose)
            except Exception:  # a bug in detection must not end the camera
                self.driver.health.judge(False, "floor detection failed")
                self.counters["detect_errors"] += 1
                if self.counters["detect_errors"] <= 5:
                    log.exception("camera detection failed on frame %d", frame.seq)
                continue
            self.last_detect_ms = (time.perf_counter() - t0) * 1e3
            self.driver.health.judge(not detection.reason, detection.reason)  # rejected frames degrade health
            self.counters["frames"] += 1
            with self._lock:
                self._result = detection
                self._result_seq += 1
                self._snapshot = {**{f"camera.{k}": v for k, v in self.detector.counters.items()},
                                  **{f"camera_worker.{k}": v for k, v in self.counters.items()}}

    def counters_snapshot(self) -> dict[str, int]:
        """The detector's and the worker's counters, as of the last frame (safe from any thread)."""
        with self._lock:
            return dict(self._snapshot)
