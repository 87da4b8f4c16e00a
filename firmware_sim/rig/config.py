"""The rig's configuration: the twin's own reading of a robotd config, plus the rig's settings.

`SimRigConfig` holds what the twin needs of the daemon's [motors] (bus, node ids, transmission,
ramp rate, watchdog bit), [ultrasonic] (sensor names, mounts, cones), [camera] (enabled,
[camera.model]) and [planning.robot] (footprint), parsed into the twin's own models
(`MotorsSection`, `UltrasonicSection`) and the robot description's (robotd.description). Nothing of
the drivers is imported: the twin mirrors the robot from the description's numbers and, with
`truth`, can simulate a robot that differs from them on purpose. `load_robotd_sections` reads
those sections from a robotd TOML file and ignores everything else in it.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from firmware_sim.odrive import MotorsSection
from firmware_sim.truth import TruthOverride
from firmware_sim.world import PhysicsParams
from robotd.description import (
    CameraModelParams,
    RobotDescription,
    RobotParams,
    UltrasonicMount,
    description_from_config,
    paper_mounts,
)

#: keys of the daemon's [camera] the rig reads (the rest is the driver's CameraConfig)
CAMERA_MODEL_KEY = "model"  # sub-table: the camera's pinhole model, distortion and mount
CAMERA_ENABLED_KEY = "enabled"  # false: the robot has no camera (the rig renders none)


class RigConfigError(ValueError):
    """A robotd config file that cannot be read or has a bad [motors], [ultrasonic] or [camera]."""


class SensorMount(UltrasonicMount):
    """One [[ultrasonic.sensors]] entry as the twin reads it: name, mount, cone, range (the
    driver's keys, port and timing, are ignored)."""

    model_config = ConfigDict(frozen=True, extra="ignore", from_attributes=True)


class UltrasonicSection(BaseModel):
    """What the twin reads of a robotd [ultrasonic] section: the sensors (other keys ignored)."""

    model_config = ConfigDict(frozen=True, extra="ignore", from_attributes=True)

    sensors: tuple[SensorMount, ...] = Field(
        default_factory=lambda: tuple(SensorMount.model_validate(m.model_dump()) for m in paper_mounts())
    )

    @field_validator("sensors", mode="before")
    @classmethod
    def _as_tables(cls, value: Any) -> Any:
        if isinstance(value, (list, tuple)):
            return [v.model_dump() if isinstance(v, BaseModel) else v for v in value]
        return value

    @property
    def names(self) -> list[str]:
        return [s.name for s in self.sensors]


class SimRigConfig(BaseModel):
    """Everything a SimRig needs besides the scenario. SI units; times in seconds."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    motors: MotorsSection = Field(default_factory=MotorsSection, description="the daemon's [motors] (bus, nodes, transmission)")
    ultrasonic: UltrasonicSection = Field(default_factory=UltrasonicSection, description="the daemon's [ultrasonic] sensors")
    camera_model: CameraModelParams = Field(
        default_factory=CameraModelParams, description="the daemon's [camera.model]: image, intrinsics, distortion, mount"
    )
    robot: RobotParams = Field(default_factory=RobotParams, description="the daemon's [planning.robot]: footprint, wheels")
    truth: TruthOverride = Field(
        default_factory=TruthOverride, description="how the simulated robot differs from the described one (with the scenario's [truth])"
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

    @property
    def description(self) -> RobotDescription:
        """The robot as the robotd config describes it (the twin's truth starts from this)."""
        return RobotDescription(
            body=self.robot,
            transmission=self.motors.transmission,
            ultrasonic=tuple(UltrasonicMount.model_validate(s.model_dump()) for s in self.ultrasonic.sensors),
            camera=self.camera_model,
            camera_enabled=self.camera_enabled,
        )


def load_robotd_sections(path: str | Path) -> dict[str, Any]:
    """The sections of a robotd config TOML the twin reads, validated into the twin's models.

    Returns {"motors": MotorsSection, "ultrasonic": UltrasonicSection, "camera_model":
    CameraModelParams, "camera_enabled": bool, "robot": RobotParams}, each the default when absent
    (keyword arguments for SimRigConfig). Every other key is ignored. Raises RigConfigError naming
    the file, the section and the key.
    """
    source = Path(path)
    try:
        data = tomllib.loads(source.read_text(encoding="utf-8"))
    except OSError as exc:
        raise RigConfigError(f"{source}: cannot read: {exc.strerror or exc}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise RigConfigError(f"{source}: not valid TOML: {exc}") from None
    camera = _table(source, data, "camera")
    model = camera.get(CAMERA_MODEL_KEY, {})
    if not isinstance(model, dict):
        raise RigConfigError(f"{source}: [camera] {CAMERA_MODEL_KEY}: expected a table")
    enabled = camera.get(CAMERA_ENABLED_KEY, True)
    if not isinstance(enabled, bool):
        raise RigConfigError(f"{source}: [camera] {CAMERA_ENABLED_KEY}: expected true or false, got {enabled!r}")
    planning = _table(source, data, "planning")
    robot = planning.get("robot", {})
    if not isinstance(robot, dict):
        raise RigConfigError(f"{source}: [planning] robot: expected a table")
    sections = {
        "motors": _validate(source, "motors", MotorsSection, _table(source, data, "motors")),
        "ultrasonic": _validate(source, "ultrasonic", UltrasonicSection, _table(source, data, "ultrasonic")),
        "camera_model": _validate(source, f"camera.{CAMERA_MODEL_KEY}", CameraModelParams, model),
        "camera_enabled": enabled,
        "robot": _validate(source, "planning.robot", RobotParams, robot),
    }
    try:
        description_from_config(data)  # the description's own checks across sections (one wheel radius)
    except ValidationError as exc:
        problems = "; ".join(str(err["msg"]).removeprefix("Value error, ") for err in exc.errors())
        raise RigConfigError(f"{source}: {problems}") from None
    except ValueError as exc:
        raise RigConfigError(f"{source}: {exc}") from None
    return sections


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
