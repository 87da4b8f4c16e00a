"""Low-rate JPEG snapshots of the camera for recordings and Foxglove (``foxglove.CompressedImage``).

A daemon thread takes the camera driver's newest frame every ``interval`` seconds, scales it to at
most ``max_width`` pixels wide, JPEG-encodes it (OpenCV) and hands ``(jpeg, stamp_ns)`` to each
target (the recorder's and the Foxglove bridge's ``camera``). It never touches the control loop;
a failing target is counted and skipped.
"""

from __future__ import annotations

import logging
import threading
from collections import Counter
from collections.abc import Callable, Sequence
from typing import Any

import cv2
import numpy as np

log = logging.getLogger(__name__)

CameraTarget = Callable[[bytes, int], None]


def encode_jpeg(image: np.ndarray, max_width: int = 640, quality: int = 70) -> bytes:
    """JPEG bytes of a BGR image, scaled down (aspect kept) when wider than ``max_width`` [px]."""
    h, w = image.shape[:2]
    if w > max_width:
        image = cv2.resize(image, (max_width, max(1, round(h * max_width / w))), interpolation=cv2.INTER_AREA)
    ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise ValueError("JPEG encoding failed")
    return buf.tobytes()


class CameraSnapshots:
    """Thread sending a JPEG of the newest camera frame to ``targets`` every ``interval`` seconds."""

    def __init__(self, camera: Callable[[], Any], targets: Sequence[CameraTarget], interval: float = 1.0,
                 max_width: int = 640) -> None:
        self._camera = camera
        self._targets = list(targets)
        self.interval = float(interval)
        self.max_width = max_width
        self.counters: Counter[str] = Counter()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="camera-snapshots", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        seen = -1
        while not self._stop.wait(self.interval):
            driver = self._camera()
            frame = driver.latest() if driver is not None else None
            if frame is None or frame.seq == seen:
                continue
            seen = frame.seq
            try:
                jpeg = encode_jpeg(frame.image, self.max_width)
            except (ValueError, cv2.error) as exc:
                self.counters["encode_errors"] += 1
                log.warning("camera snapshot not encoded: %s", exc)
                continue
            for target in self._targets:
                try:
                    target(jpeg, frame.t_ns)
                except Exception as exc:  # a broken exporter must not stop the others
                    self.counters["target_errors"] += 1
                    if self.counters["target_errors"] <= 10:
                        log.warning("camera snapshot target %r failed: %s", target, exc)
            self.counters["snapshots"] += 1

    def sink(self, topic: str, message: Any, log_time_ns: int) -> None:
        """Not a telemetry consumer (the exporters' common interface)."""

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
