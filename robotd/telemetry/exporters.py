"""The daemon's live telemetry exporters, from its configuration: ``[foxglove]`` and ``[ros2]``.

Each exporter has ``sink(topic, message, log_time_ns)`` (a ``TelemetryPublisher`` sink, called in
the publisher's thread, never on the control loop) and ``close()``.
"""

from __future__ import annotations

from typing import Any


def open_exporters(cfg: Any) -> list[Any]:
    """The exporters a ``DaemonConfig`` enables (none by default)."""
    out: list[Any] = []
    if cfg.foxglove.enabled:
        from .foxglove_live import open_daemon_server

        server = open_daemon_server(cfg)
        if server is not None:
            out.append(server)
    return out
