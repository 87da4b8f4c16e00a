"""The robot a daemon configuration describes, as the closed-loop benches drive it.

`robotd-bench nav --config FILE` runs the scenarios with what robotd itself would run from FILE:
the resolved [planning] (its period from [control] rate_hz, eq 9's window from the period), the
resolved [perception] (the tracker's clocks counted in cycles below 10 Hz), the [ultrasonic]
sensors' mounts and whether [camera] is used, with its pinhole model. The scenario decides the
world (field, start, goal); [sim], the ports and the buses are not used.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from hal.ultrasonic import UltrasonicSensorConfig, paper_layout
from robotd.description.camera import CameraModelParams
from robotd.perception.camera_obstacles import CameraPerceptionParams
from robotd.perception.pipeline import PerceptionParams
from robotd.service.config import DaemonConfig

# set per run from the scenario and the bench's own arguments
RUN_KEYS = ("workspace", "planner", "seed")
A02YYUW_RATE_HZ = 10.0  # [Hz] frames per second of the shipped sensor (the twin's default)


@dataclass(frozen=True)
class SensorSetup:
    """What perception mode "sensors" simulates and runs: the ultrasonic sensors (mounts in
    base_link) and their frame rate [Hz], the camera's model (None: no camera), and the
    pipeline's and the floor detector's parameters."""

    sensors: list[UltrasonicSensorConfig] = field(default_factory=paper_layout)
    ultrasonic_rate_hz: float = A02YYUW_RATE_HZ
    camera: CameraModelParams | None = field(default_factory=CameraModelParams)
    perception: PerceptionParams = field(default_factory=PerceptionParams)
    camera_perception: CameraPerceptionParams = field(default_factory=CameraPerceptionParams)


@dataclass(frozen=True)
class BenchRobot:
    """A run's robot: `planning` is merged into the controller's defaults (nav_episode's
    overrides; the run's workspace, planner and seed are set on top), `sensors` is the
    "sensors" perception mode's setup. The defaults are the shipped robot at 10 Hz."""

    planning: dict[str, Any] = field(default_factory=dict)
    sensors: SensorSetup = field(default_factory=SensorSetup)
    source: str = "defaults"


def from_daemon_config(cfg: DaemonConfig, source: str, ultrasonic_rate_hz: float = A02YYUW_RATE_HZ) -> BenchRobot:
    """The robot `cfg` (a loaded, resolved robotd configuration) describes; `source` names it in
    the benchmark's records."""
    planning = cfg.planning.model_dump(exclude=set(RUN_KEYS))
    setup = SensorSetup(
        sensors=list(cfg.ultrasonic.sensors),
        ultrasonic_rate_hz=ultrasonic_rate_hz,
        camera=cfg.camera.model if cfg.camera.enabled else None,
        perception=cfg.perception.pipeline_params(),
        camera_perception=cfg.perception.camera,
    )
    return BenchRobot(planning=planning, sensors=setup, source=source)
