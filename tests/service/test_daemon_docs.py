"""docs/ document every key of the daemon's own configuration sections and every exit code."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from pydantic import BaseModel

from hal.camera.config import CameraConfig
from robotd.perception.pipeline import PerceptionParams
from robotd.service import config as c
from robotd.service.summary import EXIT_CODES

ROOT = Path(__file__).resolve().parents[2]
# the generated reference tables, what the sections do, the daemon page
DOCS = ("docs/reference/config.md", "docs/configuration.md", "docs/daemon.md")
DOC = "".join((ROOT / name).read_text() for name in DOCS)

SECTIONS: list[tuple[str, type[BaseModel]]] = [
    ("initial_pose", c.PoseConfig),
    ("goal_policy", c.GoalLimits),
    ("goal", c.GoalConfig),
    ("safety.ultrasonic", c.StalePolicy),
    ("safety.camera", c.StalePolicy),
    ("safety.encoders", c.StalePolicy),
    ("safety.motor_fault", c.MotorFaultPolicy),
    ("control", c.ControlConfig),
    ("telemetry", c.TelemetryConfig),
    ("sim", c.SimConfig),
    ("recording", c.RecordingConfig),
    ("foxglove", c.FoxgloveConfig),
    ("ros2", c.Ros2Config),
]


def _documented(key: str) -> bool:
    # a row `key` | ..., or a row listing several keys of one section: `goal.x`, `goal.y`
    return bool(re.search(rf"`{re.escape(key)}`", DOC))


@pytest.mark.parametrize(("prefix", "model"), SECTIONS, ids=[s[0] for s in SECTIONS])
def test_every_key_of_the_daemons_sections_is_documented(prefix: str, model: type[BaseModel]) -> None:
    missing = [f"{prefix}.{name}" for name in model.model_fields if not _documented(f"{prefix}.{name}")]
    assert not missing, f"not in {', '.join(DOCS)}: {missing}"


def test_top_level_keys_and_the_additions_to_camera_and_perception_are_documented() -> None:
    missing = [k for k in c.DaemonConfig.model_fields if f"`{k}`" not in DOC and f"[{k}]" not in DOC]
    assert not missing
    extra_camera = set(c.CameraSection.model_fields) - set(CameraConfig.model_fields)
    extra_perception = set(c.PerceptionSection.model_fields) - set(PerceptionParams.model_fields)
    assert {f"camera.{k}" for k in extra_camera} <= set(re.findall(r"`(camera\.\w+)`", DOC))
    assert all(f"[perception.{k}]" in DOC for k in extra_perception)


@pytest.mark.parametrize(("outcome", "code"), sorted(EXIT_CODES.items()))
def test_exit_codes_are_documented(outcome: str, code: int) -> None:
    assert re.search(rf"^\| {code} \|", DOC, re.M), f"exit status {code} ({outcome}) missing"
