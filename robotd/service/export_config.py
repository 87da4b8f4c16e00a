"""Config sections for recording and exporting telemetry: ``[recording]``, ``[foxglove]``, ``[ros2]``.

Each is a strict pydantic model (unknown keys, inf/NaN and strings for numbers are errors). Sizes in
bytes, times in seconds.
"""

from __future__ import annotations

from enum import StrEnum

from pydantic import BaseModel, ConfigDict, Field

MIB = 1024 * 1024


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True, frozen=True)


class Compression(StrEnum):
    ZSTD = "zstd"
    LZ4 = "lz4"
    NONE = "none"


class RecordingConfig(_Strict):
    """``[recording]``: every telemetry message to rotating MCAP files (what systemd runs record)."""

    enabled: bool = Field(False, description="record while the daemon runs (robotd --record FILE records one file instead)")
    dir: str = Field("recordings", min_length=1,
                     description="folder of the files; relative to the working directory (/var/lib/robotd under systemd)")
    prefix: str = Field("robotd", pattern=r"^[A-Za-z0-9_\-]{1,32}$",
                        description="file names are <prefix>-<robot_id>-<UTC start time>.mcap")
    max_file_size: int = Field(64 * MIB, ge=1 * MIB, le=64 * 1024 * MIB, description="start a new file past this size [bytes] (a file may end up to one 256 KiB chunk beyond)")
    max_file_duration: float = Field(3600.0, ge=1.0, le=86400.0, description="start a new file after this long [s]")
    keep_files: int = Field(48, ge=1, le=100000, description="delete the oldest files beyond this many")
    max_total_size: int = Field(2048 * MIB, ge=1 * MIB, le=1024 * 1024 * MIB,
                                description="delete the oldest files while all of them together exceed this [bytes]")
    flush_interval: float = Field(0.5, gt=0.0, le=10.0,
                                  description="close the MCAP chunk at least this often [s]: a crash (SIGKILL) loses at most "
                                  "this much")
    fsync: bool = Field(False, description="also fsync at every flush (survives power loss; more flash wear)")
    compression: Compression = Field(Compression.ZSTD, strict=False, description="chunk compression: zstd, lz4 or none")
    foxglove: bool = Field(True, description="also write Foxglove well-known schema channels (3D panel, Log)")
    camera_interval: float = Field(1.0, ge=0.0, le=3600.0,
                                   description="a JPEG of the camera (foxglove.CompressedImage) this often [s]; 0: none")


class FoxgloveConfig(_Strict):
    """``[foxglove]``: a Foxglove WebSocket server inside the daemon (off the robot, prefer robotctl foxglove)."""

    enabled: bool = Field(False, description="serve the live telemetry to Foxglove from the daemon")
    host: str = Field("127.0.0.1", min_length=1, description="address to listen on (127.0.0.1: this machine only)")
    port: int = Field(8765, ge=1, le=65535, description="TCP port of the WebSocket server")
    camera_interval: float = Field(0.5, ge=0.0, le=3600.0,
                                   description="a JPEG camera preview (foxglove.CompressedImage) this often [s]; 0: none")


class Ros2Distro(StrEnum):
    """The ROS 2 release whose message definitions are used (they differ, e.g. Marker, Range)."""

    HUMBLE = "humble"
    JAZZY = "jazzy"


class Ros2Config(_Strict):
    """``[ros2]``: also publish ROS 2 standard messages (CDR) under the zenoh-bridge-ros2dds key layout."""

    enabled: bool = Field(False, description="publish state, path, obstacles, ranges and health as ROS 2 messages "
                          "(needs the ros2 extra: rosbags)")
    namespace: str = Field("", pattern=r"^([A-Za-z][A-Za-z0-9_]*(/[A-Za-z][A-Za-z0-9_]*)*)?$",
                           description="ROS namespace of the topics, e.g. robot1 -> /robot1/odom (default: the robot_id)")
    distro: Ros2Distro = Field(Ros2Distro.JAZZY, strict=False, description="message definitions of this ROS 2 release: humble or jazzy")


__all__ = ["Compression", "FoxgloveConfig", "RecordingConfig", "Ros2Config", "Ros2Distro"]
