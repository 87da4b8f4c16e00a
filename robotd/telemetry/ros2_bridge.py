"""Publishing ``ros2_msgs`` over zenoh (the daemon's ``[ros2]``): one zenoh publisher per ROS 2 topic.

A ``TelemetryPublisher`` sink: runs in the publisher's thread, never on the control loop. Needs
the ``ros2`` extra (rosbags). The payload is CDR; the keys are zenoh-bridge-ros2dds' layout.
"""

from __future__ import annotations

import logging
import threading
from collections import Counter
from collections.abc import Mapping
from typing import Any

import zenoh

from .ros2_msgs import Distro, RangeSpec, Ros2Encoder

log = logging.getLogger(__name__)


class Ros2Publisher:
    """Puts the CDR messages of each telemetry message on ``session`` (publishers declared on first use)."""

    def __init__(self, session: Any, encoder: Ros2Encoder) -> None:
        self.session = session
        self.encoder = encoder
        self._publishers: dict[str, Any] = {}
        self._lock = threading.Lock()
        self.counters: Counter[str] = Counter()

    def sink(self, topic: str, message: Mapping[str, Any], log_time_ns: int) -> None:
        try:
            out = self.encoder.encode(topic, message)
        except (KeyError, TypeError, ValueError) as exc:
            self.counters["invalid"] += 1
            if self.counters["invalid"] <= 10:
                log.warning("ros2: %s not encoded: %s", topic, exc)
            return
        with self._lock:
            for m in out:
                pub = self._publishers.get(m.key)
                if pub is None:
                    pub = self.session.declare_publisher(m.key, encoding=zenoh.Encoding.APPLICATION_CDR)
                    self._publishers[m.key] = pub
                pub.put(m.cdr)
                self.counters["published"] += 1

    def close(self) -> None:
        with self._lock:
            for pub in self._publishers.values():
                try:
                    pub.undeclare()
                except Exception as exc:  # the session may already be closing
                    log.debug("ros2: undeclare failed: %s", exc)
            self._publishers.clear()


def encoder_for(cfg: Any) -> Ros2Encoder:
    """The encoder a ``DaemonConfig`` describes: namespace (default: the robot id), distro, sensor cones."""
    ranges = {
        s.name: RangeSpec(field_of_view=2.0 * s.cone_half_angle, min_range=s.min_range, max_range=s.max_range)
        for s in cfg.ultrasonic.sensors
    }
    return Ros2Encoder(cfg.ros2.namespace or cfg.robot_id, Distro(cfg.ros2.distro.value), ranges)
