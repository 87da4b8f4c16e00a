"""The rig reads the driver sections of a robotd config with the hal models and ignores the rest."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from firmware_sim.odrive import MotorsSection
from firmware_sim.rig import RigConfigError, SimRigConfig, load_robotd_sections
from firmware_sim.rig.config import UltrasonicSection
from hal.motors.config import MotorsConfig
from hal.ultrasonic.config import UltrasonicConfig
from robotd.description import CameraModelParams, RobotDescription

ROBOTD_TOML = """
[robot]
id = "bench-1"

[control]
rate_hz = 10

[planning.robot]
wheel_radius = 0.2
length = 0.8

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
    motors, ultrasonic, model = (sections[k] for k in ("motors", "ultrasonic", "camera_model"))
    assert isinstance(motors, MotorsSection) and motors.node_ids == (3, 4)
    assert motors.transmission.gear_ratio == 2.5 and motors.transmission.direction_left == -1
    assert isinstance(ultrasonic, UltrasonicSection) and ultrasonic.names == ["front", "back"]
    assert ultrasonic.sensors[1].mount.yaw == pytest.approx(math.pi, abs=1e-5)
    assert "camera" not in sections  # the driver's [camera] keys are not the twin's business
    assert isinstance(model, CameraModelParams) and (model.width, model.height, model.pitch_deg) == (160, 120, 25.0)
    assert sections["camera_enabled"] is False
    config = SimRigConfig(**sections)
    assert not config.camera_enabled
    assert (config.bus_interface, config.bus_channel) == ("socketcan", "vcan0")
    assert SimRigConfig(**sections, can_interface="virtual").bus_interface == "virtual"
    assert sections["robot"].length == 0.8
    described = config.description
    assert described.transmission.wheel_radius == described.body.wheel_radius == 0.2
    assert [s.name for s in described.ultrasonic] == ["front", "back"]


def test_absent_sections_are_the_defaults(tmp_path: Path) -> None:
    path = tmp_path / "robotd.toml"
    path.write_text("[robot]\nid = 'x'\n")
    sections = load_robotd_sections(path)
    assert sections["motors"] == MotorsSection()
    assert sections["ultrasonic"] == UltrasonicSection()
    assert sections["camera_model"] == CameraModelParams()
    assert sections["camera_enabled"] is True
    assert SimRigConfig(**sections).description == RobotDescription()


def test_the_twins_reading_of_the_sections_matches_robotds() -> None:
    """The twin parses [motors] and [ultrasonic] into its own models: same defaults, same numbers."""
    motors, twin_motors = MotorsConfig(), MotorsSection()
    for key in MotorsSection.model_fields:
        assert getattr(twin_motors, key) == getattr(motors, key), key
    assert MotorsSection.model_validate(MotorsConfig(node_id_left=5, channel="x")).node_ids == (5, 1)
    sensors = UltrasonicConfig().sensors
    assert [s.model_dump() for s in UltrasonicSection().sensors] == [
        {k: v for k, v in s.model_dump().items() if k in UltrasonicSection().sensors[0].model_dump()} for s in sensors
    ]
    assert UltrasonicSection.model_validate(UltrasonicConfig()).names == [s.name for s in sensors]


def test_driver_only_keys_are_left_to_robotd(tmp_path: Path) -> None:
    path = tmp_path / "robotd.toml"
    path.write_text("[motors]\nnode_id = 1\n[camera]\nbackend = 'vhs'\n")
    assert load_robotd_sections(path)["motors"] == MotorsSection()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[motors]\nnode_id_left = 99\n", r"\[motors\] node_id_left: .*less than or equal to 63.*99"),
        ("[ultrasonic]\nsensors = [{ name = 'a' }]\n", r"\[ultrasonic\] sensors\.0\.mount: Field required"),
        ("[motors.transmission]\nwheel_radius = 0.2\n", r"wheel_radius.*one robot, one wheel radius"),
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
