"""The daemon's configuration: every error names the key, the value and what was expected; the
resolution against the sim scenario; the shipped config.toml and examples/robot.toml."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from robotd.service.config import ConfigError, DaemonConfig, load_config, parse_config
from robotd.service.main import main

ROOT = Path(__file__).resolve().parents[2]
WS = {"x_min": 0.0, "x_max": 10.0, "y_min": 0.0, "y_max": 8.0}


def _error(data: dict) -> str:
    with pytest.raises(ConfigError) as info:
        parse_config(data, "robot.toml")
    text = str(info.value)
    assert "\n" not in text
    assert text.startswith("robot.toml: ")
    return text


@pytest.mark.parametrize(
    ("data", "expected"),
    [
        ({"workspace": WS, "motors": {"node_id_left": 99}}, "motors.node_id_left = 99: expected less than or equal to 63"),
        ({"workspace": WS, "motrs": {}}, "motrs: unknown key; expected one of: camera, control, foxglove, goal"),
        ({"workspace": WS, "planning": {"dwa": {"v_resolution": 0}}}, "planning.dwa.v_resolution = 0: expected greater than 0"),
        ({"workspace": WS, "safety": {"ultrasonic": {"max_age": 0.5, "action": "hover"}}},
         "safety.ultrasonic.action = 'hover': expected 'slow' or 'stop'"),
        ({"workspace": WS, "control": {"rate_hz": "fast"}}, "control.rate_hz = 'fast': expected a valid number"),
        ({"workspace": WS, "ultrasonic": {"sensors": [{"name": "a", "mount": {"x": 0, "y": 0}, "prt": "/dev/x"}]}},
         "ultrasonic.sensors[0].prt: unknown key; expected one of: baudrate, cone_half_angle"),
        ({"workspace": WS, "camera": {"model": {"hfov_deg": 500}}}, "camera.model.hfov_deg = 500: expected less than 179"),
        ({"workspace": WS, "zenoh": {"listen": ["127.0.0.1:7447"]}}, "zenoh.listen"),
        ({"workspace": WS, "goal": {"x": 40.0, "y": 1.0}}, "goal = (40, 1): expected a point inside the workspace"),
        ({"workspace": WS, "goal": {"x": 4.0, "y": 1.0, "tolerance": 9.0}}, "goal.tolerance = 9: expected a value in [0.05, 5] m"),
        ({"workspace": WS, "zenoh": {"robot_id": "other"}}, "zenoh.robot_id = 'other': expected robot_id = 'robot1'"),
        ({"workspace": WS, "planning": {"workspace": [0, 0, 5, 5]}}, "planning.workspace = [0.0, 0.0, 5.0, 5.0]: set by the top-level [workspace]"),
        ({"workspace": WS, "planning": {"control_period": 0.05}}, "planning.control_period = 0.05: expected 1 / control.rate_hz = 0.1 s"),
        ({"workspace": WS, "motors": {"transmission": {"wheel_radius": 0.1}}},
         "motors.transmission.wheel_radius = 0.1: expected planning.robot.wheel_radius = 0.18"),
        ({}, "workspace: missing"),
        ({"workspace": WS, "initial_pose": {"x": 20.0, "y": 1.0}}, "initial_pose = (x 20, y 1, yaw 0): expected a position inside the workspace"),
        ({"sim": {"enabled": True, "scenario": "no_such_field"}}, "sim.scenario = 'no_such_field': scenario 'no_such_field': no such file"),
        ({"sim": {"enabled": True, "faults": ["can_loss=2"]}}, "sim.faults"),
        ({"sim": {"enabled": True}, "initial_pose": {"x": 1.0, "y": 1.0}}, "initial_pose = (x 1, y 1, yaw 0): differs from the start"),
        ({"workspace": WS, "robot_id": "robot/1"}, "robot_id = 'robot/1': expected"),
    ],
)
def test_errors_name_key_value_and_expectation(data: dict, expected: str) -> None:
    assert expected in _error(data)


def test_several_errors_are_one_line() -> None:
    text = _error({"workspace": WS, "motors": {"node_id_left": -1}, "control": {"rate_hz": 0}})
    assert "motors.node_id_left = -1" in text and "control.rate_hz = 0" in text and "; " in text


def test_sim_resolves_pose_workspace_goal_and_derived_planning_keys() -> None:
    cfg = parse_config({"sim": {"enabled": True, "scenario": "env1"}, "control": {"rate_hz": 20.0}})
    assert cfg.initial_pose_tuple == pytest.approx((2.0, 2.0, 0.785398))
    assert (cfg.workspace.x_max, cfg.workspace.y_max, cfg.workspace.margin) == (30.0, 30.0, 0.5)
    assert (cfg.goal.x, cfg.goal.y, cfg.goal.tolerance) == (28.0, 28.0, 0.3)
    assert cfg.planning.workspace == (0.0, 0.0, 30.0, 30.0)
    assert cfg.planning.control_period == pytest.approx(0.05)
    assert cfg.planning.dwa.window_time == pytest.approx(0.05)  # eq 9's window: one control period
    assert cfg.zenoh.robot_id == "robot1"
    assert cfg.goal_policy_model.workspace == cfg.workspace


def test_the_tracker_memory_counts_cycles_below_the_shipped_rate() -> None:
    # at 0.8 Hz (1.25 s, a slow computer's rate) the tracker's clocks grow 12.5 times: a tentative
    # track survives to the next cycle, an obstacle out of view is remembered 100 cycles
    slow = parse_config({"workspace": WS, "control": {"rate_hz": 0.8}}).perception.pipeline_params().tracker
    assert (slow.max_age, slow.tentative_max_age) == (pytest.approx(125.0), pytest.approx(12.5))
    for rate in (10.0, 20.0):  # the shipped rate and faster: as configured
        fast = parse_config({"workspace": WS, "control": {"rate_hz": rate}}).perception.pipeline_params().tracker
        assert (fast.max_age, fast.tentative_max_age) == (10.0, 1.0)
    kept = parse_config({"workspace": WS, "control": {"rate_hz": 0.8}, "perception": {"tracker": {"max_age": 20.0}}})
    tracker = kept.perception.pipeline_params().tracker
    assert (tracker.max_age, tracker.tentative_max_age) == (20.0, pytest.approx(12.5))


def test_an_explicit_dynamic_window_time_is_kept() -> None:
    cfg = parse_config({"workspace": WS, "control": {"rate_hz": 2.0}, "planning": {"dwa": {"window_time": 0.2}}})
    assert (cfg.planning.control_period, cfg.planning.dwa.window_time) == (pytest.approx(0.5), pytest.approx(0.2))


def test_explicit_keys_win_and_agreeing_duplicates_are_fine() -> None:
    cfg = parse_config({
        "robot_id": "r2",
        "workspace": WS,
        "initial_pose": {"x": 1.0, "y": 2.0, "yaw": math.pi / 2},
        "goal": {"x": 8.0, "y": 6.0},
        "goal_policy": {"default_tolerance": 0.5},
        "zenoh": {"robot_id": "r2"},
        "planning": {"workspace": [0.0, 0.0, 10.0, 8.0]},
    })
    assert cfg.initial_pose_tuple == (1.0, 2.0, math.pi / 2)
    assert cfg.goal.tolerance == 0.5
    assert cfg.zenoh.robot_id == "r2"
    no_goal = parse_config({"sim": {"enabled": True, "use_scenario_goal": False}})
    assert no_goal.goal is None


def test_shipped_configs_validate() -> None:
    default = load_config(ROOT / "config.toml")
    assert default.sim.enabled and default.goal is not None
    robot = load_config(ROOT / "examples" / "robot.toml")
    assert not robot.sim.enabled
    assert (robot.motors.interface, robot.motors.channel) == ("socketcan", "can0")
    # the stable names of udev/70-robotd.rules (a CH340 has no serial number for /dev/serial/by-id)
    assert all(s.port == f"/dev/robotd/us_{s.name}" for s in robot.ultrasonic.sensors)
    assert robot.camera.source == "/dev/robotd/camera"
    assert isinstance(robot, DaemonConfig)


def test_unreadable_and_invalid_toml_files(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read the configuration"):
        load_config(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[sim\nenabled = true\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(bad)


def test_cli_exits_2_with_the_error_before_touching_anything(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text("[workspace]\nx_min = 0\nx_max = 5\ny_min = 0\ny_max = 5\n[safety.camera]\nmax_age = -1\naction = 'stop'\n")
    assert main(["--config", str(cfg)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "safety.camera.max_age = -1: expected greater than 0" in err[0]


def test_cli_checks_files_named_by_the_zenoh_section(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text(
        "[workspace]\nx_min = 0\nx_max = 5\ny_min = 0\ny_max = 5\n"
        f"[zenoh.auth]\ndictionary_file = '{tmp_path / 'nope.txt'}'\n"
    )
    assert main(["--config", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert "nope.txt" in err and "zenoh.auth.dictionary_file" in err
