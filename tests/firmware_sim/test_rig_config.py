"""The rig reads the driver sections of a robotd config with the hal models and ignores the rest."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from firmware_sim.rig import RigConfigError, SimRigConfig, load_robotd_sections
from hal.camera.config import CameraConfig
from hal.motors.config import MotorsConfig
from hal.ultrasonic.config import UltrasonicConfig
from robotd.perception.camera_model import CameraModelParams

ROBOTD_TOML = """
[robot]
id = "bench-1"

[control]
rate_hz = 10

[motors]
interface = "socketcan"
channel = "vcan0"
node_id_left = 3
node_id_right = 4
transmission = { gear_ratio = 2.5, wheel_radius = 0.2, direction_left = -1, direction_right = 1 }

[[ultrasonic.sensors]]
name = "front"
mount = { x = 0.375, y = 0.0, yaw = 0.0 }

[[ultrasonic.sensors]]
name = "back"
mount = { x = -0.375, y = 0.0, yaw = 3.14159 }

[camera]
source = "http://127.0.0.1:8080/stream"
stall_timeout = 2.0
enabled = false

[camera.model]
width = 160
height = 120
pitch_deg = 25.0

[zenoh]
mode = "peer"
"""


def test_reads_motors_ultrasonic_camera_and_ignores_other_sections(tmp_path: Path) -> None:
    path = tmp_path / "robotd.toml"
    path.write_text(ROBOTD_TOML)
    sections = load_robotd_sections(path)
    motors, ultrasonic, camera, model = (sections[k] for k in ("motors", "ultrasonic", "camera", "camera_model"))
    assert isinstance(motors, MotorsConfig) and motors.node_ids == (3, 4)
    assert motors.transmission.gear_ratio == 2.5 and motors.transmission.direction_left == -1
    assert isinstance(ultrasonic, UltrasonicConfig) and [s.name for s in ultrasonic.sensors] == ["front", "back"]
    assert ultrasonic.sensors[1].mount.yaw == pytest.approx(math.pi, abs=1e-5)
    assert isinstance(camera, CameraConfig) and camera.stall_timeout == 2.0
    assert isinstance(model, CameraModelParams) and (model.width, model.height, model.pitch_deg) == (160, 120, 25.0)
    assert sections["camera_enabled"] is False
    config = SimRigConfig(**sections)
    assert not config.camera_enabled
    assert (config.bus_interface, config.bus_channel) == ("socketcan", "vcan0")
    assert SimRigConfig(**sections, can_interface="virtual").bus_interface == "virtual"


def test_absent_sections_are_the_defaults(tmp_path: Path) -> None:
    path = tmp_path / "robotd.toml"
    path.write_text("[robot]\nid = 'x'\n")
    sections = load_robotd_sections(path)
    assert sections["motors"] == MotorsConfig()
    assert sections["ultrasonic"] == UltrasonicConfig()
    assert sections["camera_model"] == CameraModelParams()
    assert sections["camera_enabled"] is True


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[motors]\nnode_id_left = 99\n", r"\[motors\] node_id_left: .*less than or equal to 63.*99"),
        ("[motors]\nnode_id = 1\n", r"\[motors\] node_id: Extra inputs"),
        ("[ultrasonic]\nsensors = [{ name = 'a' }]\n", r"\[ultrasonic\] sensors\.0\.mount: Field required"),
        ("[camera]\nbackend = 'vhs'\n", r"\[camera\] backend:"),
        ("[camera.model]\nhfov_deg = 500\n", r"\[camera\.model\] hfov_deg:"),
        ("[camera]\nmodel = 3\n", r"\[camera\] model: expected a table"),
        ("[camera]\nenabled = 'yes'\n", r"\[camera\] enabled: expected true or false"),
        ("motors = 5\n", r"\[motors\] must be a table"),
        ("[motors\n", "not valid TOML"),
    ],
)
def test_errors_name_the_file_section_and_key(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(RigConfigError, match=message) as info:
        load_robotd_sections(path)
    assert str(path) in str(info.value)


def test_missing_file_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(RigConfigError, match="cannot read"):
        load_robotd_sections(tmp_path / "nope.toml")
