"""Motor configuration, wheel <-> motor conversion and the backend registry."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from hal.motors import base
from hal.motors.base import BackendNotFoundError, create_motor_driver, load_backend
from hal.motors.config import MotorsConfig
from hal.motors.odrive_can import OdriveCanMotors
from robotd.description import RobotParams, WheelTransmission


def test_defaults_follow_the_robot_and_the_odrive() -> None:
    cfg = MotorsConfig()
    assert cfg.bitrate == 250_000
    assert cfg.node_ids == (0, 1)
    assert cfg.transmission.wheel_radius == RobotParams().wheel_radius
    assert cfg.heartbeat_timeout == pytest.approx(0.3)
    assert cfg.watchdog_error_bit == 0x800


@pytest.mark.parametrize(
    ("overrides", "key"),
    [
        ({"bitrat": 500_000}, "bitrat"),
        ({"node_id_left": 64}, "node_id_left"),
        ({"node_id_left": 1, "node_id_right": 1}, "must differ"),
        ({"transmission": {"direction_left": 2}}, "direction_left"),
        ({"transmission": {"gear_ratio": 0}}, "gear_ratio"),
        ({"transmission": {"wheel_size": 0.2}}, "wheel_size"),
        ({"input_mode": "trap_traj"}, "input_mode"),
        ({"watchdog_error_bit": 0x3}, "single bit"),
        ({"send_timeout": 0}, "send_timeout"),
    ],
)
def test_bad_configuration_names_the_key(overrides: dict[str, object], key: str) -> None:
    with pytest.raises(ValidationError, match=key):
        MotorsConfig.model_validate(overrides)


def test_one_wheel_turn_per_second() -> None:
    t = WheelTransmission(gear_ratio=1.0, wheel_radius=0.18, direction_left=1, direction_right=-1)
    rim = 2 * math.pi * 0.18
    np.testing.assert_allclose(t.rim_speed_to_motor([rim, rim]), [1.0, -1.0])
    np.testing.assert_allclose(t.motor_to_rim_speed([1.0, -1.0]), [rim, rim])
    np.testing.assert_allclose(t.motor_to_wheel_angle([1.0, -1.0]), [2 * math.pi, 2 * math.pi])


def test_gear_ratio_multiplies_motor_turns() -> None:
    t = WheelTransmission(gear_ratio=10.0, wheel_radius=0.1, direction_left=1, direction_right=1)
    np.testing.assert_allclose(t.wheel_angle_to_motor([2 * math.pi, -math.pi]), [10.0, -5.0])
    assert t.rim_limit_to_motor(2 * math.pi * 0.1) == pytest.approx(10.0)
    speeds = np.array([0.37, -0.12])
    np.testing.assert_allclose(t.motor_to_rim_speed(t.rim_speed_to_motor(speeds)), speeds)


def test_registry_loads_the_odrive_backend() -> None:
    assert load_backend("odrive_can") is OdriveCanMotors
    driver = create_motor_driver(MotorsConfig(interface="virtual", channel="unused"))
    assert isinstance(driver, OdriveCanMotors) and driver.lifecycle == "unconfigured"


def test_unknown_backend_names_itself_and_the_choices() -> None:
    with pytest.raises(BackendNotFoundError, match=r"'roboclaw'.*odrive_can"):
        create_motor_driver(MotorsConfig(backend="roboclaw"))


def test_missing_backend_module_is_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(base.BACKENDS, "ghost", ("hal.motors.no_such_module", "Ghost"))
    with pytest.raises(BackendNotFoundError, match=r"'ghost'.*hal\.motors\.no_such_module"):
        load_backend("ghost")
    monkeypatch.setitem(base.BACKENDS, "notadriver", ("hal.motors.config", "MotorsConfig"))
    with pytest.raises(BackendNotFoundError, match="is not a MotorDriver"):
        load_backend("notadriver")


def test_backend_override_takes_a_class() -> None:
    class Recorder(OdriveCanMotors):
        pass

    driver = create_motor_driver(MotorsConfig(backend="nonexistent"), backend=Recorder)
    assert type(driver) is Recorder
