"""Telemetry in other ecosystems' formats: Foxglove well-known schemas, ROS 2 CDR messages.

Pure encoders (robotd telemetry message in, encoded messages out) live apart from the I/O that
records or serves them (``robotd.service.recorder``, ``foxglove_live``, ``ros2_bridge``).
"""
