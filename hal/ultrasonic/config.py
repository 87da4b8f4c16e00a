"""Configuration of the ultrasonic range sensors: one serial port and one mount pose per sensor.

The mount poses, cones and ranges are the robot description's (robotd.description.ultrasonic:
base_link, REP-103, metres and radians; defaults: the paper's layout); this module adds the
serial side.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field, model_validator

from robotd.description import UltrasonicMount, paper_mounts

from .plausibility import PlausibilityParams


class _Model(BaseModel):
    # allow_inf_nan=False: a NaN mount or range would silently blind a sensor; it is a config error
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class UltrasonicSensorConfig(UltrasonicMount):
    """One A02YYUW-style sensor on its own serial port (9600 8N1): the robot description's mount
    and cone (robotd.description.UltrasonicMount) plus the port and its timing."""

    port: str | None = Field(
        None, description="serial device path (e.g. /dev/serial/by-id/...); None: not connected"
    )
    stale_after: float = Field(0.5, gt=0, le=60, description="seconds without a frame before the sensor is stale")
    baudrate: int = Field(9600, gt=0, le=4_000_000, description="serial bit rate [bit/s]")


def paper_layout() -> list[UltrasonicSensorConfig]:
    """The paper's four sensors (robotd.description.paper_mounts) with their ports left unset."""
    return [UltrasonicSensorConfig.model_validate(m.model_dump()) for m in paper_mounts()]


class UltrasonicConfig(_Model):
    """The daemon's [ultrasonic] section: every sensor plus the reopen back-off of the ports."""

    sensors: list[UltrasonicSensorConfig] = Field(default_factory=paper_layout, max_length=16)
    reopen_initial: float = Field(0.2, gt=0, le=60, description="first delay before reopening a lost port [s]")
    reopen_max: float = Field(5.0, gt=0, le=600, description="longest delay between reopen attempts [s]")
    read_chunk: int = Field(4096, ge=4, le=1 << 20, description="most bytes read from a port per wake-up")
    plausibility: PlausibilityParams = Field(
        default_factory=PlausibilityParams, description="limits of what a surface and a healthy line can do"
    )

    @model_validator(mode="after")
    def _check(self) -> UltrasonicConfig:
        names = [s.name for s in self.sensors]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ValueError(f"sensor names must be unique; repeated: {duplicates}")
        if self.reopen_max < self.reopen_initial:
            raise ValueError(f"reopen_max ({self.reopen_max}) must be >= reopen_initial ({self.reopen_initial})")
        return self

    def with_ports(self, ports: dict[str, str]) -> UltrasonicConfig:
        """A copy with the named sensors' ports replaced (e.g. by a twin's pty paths)."""
        unknown = sorted(set(ports) - {s.name for s in self.sensors})
        if unknown:
            raise ValueError(f"no sensor named {unknown}")
        sensors = [s.model_copy(update={"port": ports.get(s.name, s.port)}) for s in self.sensors]
        return self.model_copy(update={"sensors": sensors})
