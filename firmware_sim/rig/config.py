"""The rig's configuration, built from the same models the daemon's drivers use.

`SimRigConfig` holds the driver-side sections ([motors], [ultrasonic], [camera] of a robotd
config) plus the camera's pinhole model and the rig's own settings. The twin is derived from the
driver sections (node ids, gear ratio, wheel radius, mirrored motors, sensor mounts), so the twin
and the drivers agree by construction. `load_robotd_sections` reads those sections from a robotd
TOML file and ignores everything else in it.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from firmware_sim.world import PhysicsParams
from hal.camera.config import CameraConfig
from hal.motors.config import MotorsConfig
from hal.ultrasonic.config import UltrasonicConfig
from robotd.perception.camera_model import CameraModelParams

#: keys of the daemon's [camera] that are not the driver's CameraConfig (robotd.service.config)
CAMERA_MODEL_KEY = "model"  # sub-table: the camera's pinhole model and mount (CameraModelParams)
CAMERA_ENABLED_KEY = "enabled"  # false: the robot has no camera (the rig renders none)


class RigConfigError(ValueError):
    """A robotd config file that cannot be read or has a bad [motors], [ultrasonic] or [camera]."""


class SimRigConfig(BaseModel):
    """Everything a SimRig needs besides the scenario. SI units; times in seconds."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    motors: MotorsConfig = Field(default_factory=MotorsConfig, description="the daemon's [motors] section")
    ultrasonic: UltrasonicConfig = Field(default_factory=UltrasonicConfig, description="the daemon's [ultrasonic]")
    camera: CameraConfig = Field(default_factory=CameraConfig, description="the daemon's [camera] (source is replaced)")
    camera_model: CameraModelParams = Field(
        default_factory=CameraModelParams, description="image size, field of view, mount pose of the camera"
    )
    can_interface: str | None = Field(
        None, min_length=1, description="python-can interface of the twin's bus; None: motors.interface"
    )
    can_channel: str | None = Field(None, min_length=1, description="channel of the twin's bus; None: motors.channel")
    tick_period: float = Field(
        0.01, gt=0.0, le=0.05, description="the one clock: the ODrive twin's tick, which steps the World [s]"
    )
    ultrasonic_rate_hz: float = Field(10.0, gt=0.0, le=50.0, description="frames per second per sensor")
    ultrasonic_noise: float = Field(0.01, ge=0.0, description="half-width of the uniform range noise [m]")
    link_dir: str | None = Field(None, description="also publish each sensor's pty as the symlink link_dir/<name>")
    heartbeat_period: float = Field(
        0.1, gt=0.0, le=10.0, description="the axes' heartbeat interval (ODrive can.heartbeat_rate_ms) [s]"
    )
    encoder_period: float = Field(
        0.01, gt=0.0, le=1.0, description="the axes' encoder-estimate interval (ODrive can.encoder_rate_ms) [s]"
    )
    axis_watchdog: float = Field(
        0.5, ge=0.0, le=60.0, description="the axes' watchdog (ODrive axis.config.watchdog_timeout) [s]; 0: off"
    )
    camera_enabled: bool = Field(True, description="render and serve the camera")
    camera_fps: float = Field(10.0, gt=0.0, le=30.0, description="frames rendered and served per second")
    camera_port: int = Field(0, ge=0, le=65535, description="MJPEG port on 127.0.0.1; 0: the OS picks one")
    camera_jpeg_quality: int = Field(80, ge=10, le=100)
    seed: int = Field(0, ge=0, description="seeds the world's disturbance, sensor noise, frame loss, camera noise")
    physics: PhysicsParams | None = Field(None, description="overrides the scenario's [physics]")

    @property
    def bus_interface(self) -> str:
        return self.can_interface or self.motors.interface

    @property
    def bus_channel(self) -> str:
        return self.can_channel or self.motors.channel


def load_robotd_sections(path: str | Path) -> dict[str, Any]:
    """The [motors], [ultrasonic] and [camera] sections of a robotd config TOML, validated.

    Returns {"motors": MotorsConfig, "ultrasonic": UltrasonicConfig, "camera": CameraConfig,
    "camera_model": CameraModelParams, "camera_enabled": bool}, each the default when absent:
    [camera] is the driver's CameraConfig plus, as in robotd's config, ``enabled`` and a
    [camera.model] sub-table (the camera's pinhole model and mount). Every other section is
    ignored. Raises RigConfigError naming the file, the section and the key.
    """
    source = Path(path)
    try:
        data = tomllib.loads(source.read_text(encoding="utf-8"))
    except OSError as exc:
        raise RigConfigError(f"{source}: cannot read: {exc.strerror or exc}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise RigConfigError(f"{source}: not valid TOML: {exc}") from None
    camera = _table(source, data, "camera")
    model = camera.pop(CAMERA_MODEL_KEY, {})
    if not isinstance(model, dict):
        raise RigConfigError(f"{source}: [camera] {CAMERA_MODEL_KEY}: expected a table")
    enabled = camera.pop(CAMERA_ENABLED_KEY, True)
    if not isinstance(enabled, bool):
        raise RigConfigError(f"{source}: [camera] {CAMERA_ENABLED_KEY}: expected true or false, got {enabled!r}")
    return {
        "motors": _validate(source, "motors", MotorsConfig, _table(source, data, "motors")),
        "ultrasonic": _validate(source, "ultrasonic", UltrasonicConfig, _table(source, data, "ultrasonic")),
        "camera": _validate(source, "camera", CameraConfig, camera),
        "camera_model": _validate(source, f"camera.{CAMERA_MODEL_KEY}", CameraModelParams, model),
        "camera_enabled": enabled,
    }


def _table(source: Path, data: dict[str, Any], name: str) -> dict[str, Any]:
    value = data.get(name, {})
    if not isinstance(value, dict):
        raise RigConfigError(f"{source}: [{name}] must be a table, got {type(value).__name__}")
    return dict(value)


def _validate(source: Path, section: str, model: type[BaseModel], values: dict[str, Any]) -> Any:
    try:
        return model.model_validate(values)
    except ValidationError as exc:
        problems = "; ".join(
            f"{'.'.join(str(p) for p in err['loc']) or '(section)'}: {err['msg']}"
            + (f" (got {err['input']!r})" if err["type"] != "missing" and not isinstance(err["input"], dict) else "")
            for err in exc.errors()
        )
        raise RigConfigError(f"{source}: [{section}] {problems}") from None
