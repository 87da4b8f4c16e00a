"""Configuration of the camera driver (the daemon's [camera] section)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

#: OpenCV capture backends by configuration name (values of cv2.CAP_*)
BACKENDS: dict[str, str] = {
    "any": "CAP_ANY",
    "ffmpeg": "CAP_FFMPEG",
    "v4l2": "CAP_V4L2",
    "gstreamer": "CAP_GSTREAMER",
}


class CameraConfig(BaseModel):
    """Where the frames come from and how hard to try when they stop (seconds, pixels)."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    source: int | str = Field(
        0, description="device index (0 = /dev/video0; a string of digits counts as one), a path, or a URL"
    )
    backend: Literal["any", "ffmpeg", "v4l2", "gstreamer"] = Field(
        "any", description="OpenCV capture backend; 'any' lets OpenCV choose"
    )
    frame_width: int | None = Field(None, ge=1, le=8192, description="width to ask a device for [px] (streams ignore it)")
    frame_height: int | None = Field(None, ge=1, le=8192, description="height to ask a device for [px]")
    fps: float | None = Field(None, gt=0, le=1000, description="frame rate to ask a device for [1/s]")
    open_timeout: float = Field(3.0, gt=0, le=60, description="give up opening the source after [s]")
    read_timeout: float = Field(1.0, gt=0, le=60, description="a read that waits longer fails [s]")
    stale_after: float = Field(0.5, gt=0, le=60, description="health is stale after this long without a new frame [s]")
    stall_timeout: float = Field(
        1.5, gt=0, le=600, description="no new (distinct) frame for this long: close and reopen the source [s]"
    )
    reopen_backoff_initial: float = Field(0.1, gt=0, le=60, description="first wait before reopening [s]")
    reopen_backoff_max: float = Field(5.0, gt=0, le=600, description="the wait doubles up to this [s]")
    reopen_backoff_factor: float = Field(2.0, ge=1.0, le=10, description="growth of the wait per failed attempt")
    detect_frozen: bool = Field(True, description="a frame identical to the previous one is not new")
    decode_mjpeg: bool = Field(
        True, description="read an MJPEG source opened by FFmpeg as JPEG packets and decode each one, so every frame "
        "comes with the size it was sent at (OpenCV's FFmpeg reader scales every frame to the first frame's size)",
    )
    join_timeout: float | None = Field(
        None, gt=0, le=60, description="stop() waits this long for the reader thread [s]; default open/read timeout + 0.5"
    )

    @field_validator("source")
    @classmethod
    def _digits_are_an_index(cls, v: int | str) -> int | str:
        if isinstance(v, str) and v.strip().isdigit():
            return int(v.strip())
        if isinstance(v, int) and v < 0:
            raise ValueError(f"a device index must be >= 0, got {v}")
        return v

    @model_validator(mode="after")
    def _check(self) -> CameraConfig:
        if isinstance(self.source, str) and not self.source.strip():
            raise ValueError("source must not be empty: a device index, a path or a URL")
        if self.reopen_backoff_max < self.reopen_backoff_initial:
            raise ValueError(
                f"reopen_backoff_max ({self.reopen_backoff_max}) must be >= reopen_backoff_initial "
                f"({self.reopen_backoff_initial})"
            )
        return self

    @property
    def stop_timeout(self) -> float:
        """How long stop() waits for the reader thread [s]."""
        if self.join_timeout is not None:
            return self.join_timeout
        return max(self.open_timeout, self.read_timeout) + 0.5
