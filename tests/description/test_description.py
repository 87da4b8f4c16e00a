"""The robot description: light to import, read from the shipped configs as robotd reads them."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from pydantic import ValidationError

from robotd.description import (
    CameraModelParams,
    RobotDescription,
    WheelTransmission,
    description_from_config,
    paper_mounts,
)
from robotd.service.config import load_config

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = [ROOT / "config.toml", ROOT / "examples" / "robot.toml"]


def test_importing_the_description_loads_nothing_else_of_the_project() -> None:
    code = (
        "import sys, robotd.description\n"
        "bad = sorted(m for m in sys.modules if m.startswith(('hal', 'firmware_sim', 'robotd.planning',"
        " 'robotd.perception', 'robotd.service', 'robotd.bench')))\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == ""


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_the_description_of_a_shipped_config_is_what_robotd_configures(path: Path) -> None:
    described = description_from_config(tomllib.loads(path.read_text()))
    config = load_config(path)
    assert described.body == config.planning.robot
    assert described.transmission == config.motors.transmission
    assert described.camera == config.camera.model
    assert described.camera_enabled == config.camera.enabled
    assert [s.name for s in described.ultrasonic] == [s.name for s in config.ultrasonic.sensors]
    for mount, sensor in zip(described.ultrasonic, config.ultrasonic.sensors, strict=True):
        assert mount.mount == sensor.mount and mount.cone_half_angle == sensor.cone_half_angle


def test_absent_tables_are_the_defaults() -> None:
    d = description_from_config({"zenoh": {"mode": "peer"}})
    assert d == RobotDescription()
    assert [m.name for m in d.ultrasonic] == [m.name for m in paper_mounts()]


def test_one_robot_one_wheel_radius() -> None:
    with pytest.raises(ValidationError, match="one robot, one wheel radius"):
        description_from_config({"motors": {"transmission": {"wheel_radius": 0.2}}})
    ok = description_from_config({"motors": {"transmission": {"wheel_radius": 0.2}}, "planning": {"robot": {"wheel_radius": 0.2}}})
    assert ok.transmission == WheelTransmission(wheel_radius=0.2)


def test_bad_tables_name_the_key() -> None:
    with pytest.raises(ValidationError, match="hfov_deg"):
        description_from_config({"camera": {"model": {"hfov_deg": 500}}})
    with pytest.raises(ValueError, match=r"ultrasonic\.sensors: expected an array"):
        description_from_config({"ultrasonic": {"sensors": 3}})
    with pytest.raises(ValidationError, match="unique"):
        mount = {"name": "a", "mount": {"x": 0.0, "y": 0.0}}
        description_from_config({"ultrasonic": {"sensors": [mount, mount]}})
    with pytest.raises(ValidationError, match="folds over"):
        CameraModelParams(k1=-0.2)
