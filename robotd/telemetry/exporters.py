"""The daemon's live telemetry exporters, from its configuration: ``[foxglove]`` and ``[ros2]``.

Each exporter has ``sink(topic, message, log_time_ns)`` (a ``TelemetryPublisher`` sink, called in
the publisher's thread, never on the control loop) and ``close()``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any


def open_exporters(cfg: Any, recorder: Any = None, camera: Callable[[], Any] | None = None,
                   session: Any = None) -> list[Any]:
    """The exporters a ``DaemonConfig`` enables (none by default).

    recorder: the daemon's recorder (gets camera snapshots when ``[recording] camera_interval`` > 0);
    camera: returns the camera driver or None (it is opened after the exporters); session: the
    daemon's zenoh session ([ros2] publishes on it).
    """
    out: list[Any] = []
    if cfg.ros2.enabled:
        try:
            from .ros2_bridge import Ros2Publisher, encoder_for
        except ImportError as exc:
            raise RuntimeError(f"[ros2] enabled but rosbags is missing (pip install 'robotd[ros2]'): {exc}") from exc
        if session is None:
            raise RuntimeError("[ros2] needs the zenoh session")
        out.append(Ros2Publisher(session, encoder_for(cfg)))
    camera_targets = []
    if recorder is not None and cfg.recording.foxglove and cfg.recording.camera_interval > 0:
        camera_targets.append((recorder.camera, cfg.recording.camera_interval))
    if cfg.foxglove.enabled:
        from .foxglove_live import open_daemon_server

        server = open_daemon_server(cfg)
        if server is not None:
            out.append(server)
            if cfg.foxglove.camera_interval > 0:
                camera_targets.append((server.bridge.camera, cfg.foxglove.camera_interval))
    if camera_targets and camera is not None and cfg.camera.enabled:
        from .camera_snapshots import CameraSnapshots

        interval = min(i for _t, i in camera_targets)
        out.append(CameraSnapshots(camera, [t for t, _i in camera_targets], interval=interval))
    return out
