"""robotd-bench nav --config: the benches drive the robot a daemon configuration describes."""

import json
import tomllib
from pathlib import Path
from typing import Any

import pytest

from firmware_sim.world import parse_scenario
from robotd.bench import nav_sensors
from robotd.bench.cli import main as bench_main
from robotd.bench.nav_episode import controller_params, run_episode
from robotd.bench.robot_setup import from_daemon_config
from robotd.service.config import load_config, parse_config
from tests.vcan.hil_calibration import limits_for

HERE = Path(__file__).parent

SLOW_SONAR_ONLY = {  # a slow robot computer (2 Hz) without a camera, one sonar moved
    "workspace": {"x_min": 0.0, "x_max": 10.0, "y_min": 0.0, "y_max": 8.0},
    "initial_pose": {"x": 2.0, "y": 4.0, "yaw": 0.0},
    "control": {"rate_hz": 2.0},
    "camera": {"enabled": False},
    "ultrasonic": {"sensors": [{"name": "front", "mount": {"x": 0.3, "y": 0.0, "yaw": 0.0}}]},
    "perception": {"tracker": {"tentative_max_age": 2.0}},
}
SCENE = {
    "name": "one circle aside",
    "world": {"width": 10.0, "height": 8.0},
    "start": {"x": 2.0, "y": 4.0, "yaw": 0.0},
    "goal": {"x": 5.0, "y": 4.0},
    "time_limit": 6.0,
    "obstacles": [{"shape": "circle", "center": [3.5, 5.5], "radius": 0.4}],
}


def test_the_robot_is_the_one_the_daemon_resolves_from_the_configuration():
    cfg = parse_config(SLOW_SONAR_ONLY)
    robot = from_daemon_config(cfg, "slow.toml")
    params = controller_params("dwa-impa", 3, parse_scenario(SCENE), robot=robot)
    # the daemon's derivations: the period from rate_hz, eq 9's window from the period
    assert params.control_period == pytest.approx(0.5) and params.dwa.window_time == pytest.approx(0.5)
    assert params.model_dump(exclude={"workspace", "planner", "seed"}) == cfg.planning.model_dump(
        exclude={"workspace", "planner", "seed"}
    )
    assert params.seed == 3 and params.workspace == (0.0, 0.0, 10.0, 8.0)  # the run's, not the configuration's
    # the tracker's clocks in cycles of 10 Hz (5 x), unless set, as robotd runs them
    assert robot.sensors.perception == cfg.perception.pipeline_params()
    assert robot.sensors.perception.tracker.max_age == pytest.approx(50.0)
    assert robot.sensors.perception.tracker.tentative_max_age == pytest.approx(2.0)
    assert [s.name for s in robot.sensors.sensors] == ["front"] and robot.sensors.camera is None


def test_a_configured_robot_without_a_camera_drives_at_its_rate_on_its_sonars(monkeypatch):
    class NoCamera:
        def __init__(self, *args, **kwargs):
            raise AssertionError("the configuration has no camera")

    monkeypatch.setattr(nav_sensors, "CameraRenderer", NoCamera)
    robot = from_daemon_config(parse_config(SLOW_SONAR_ONLY), "slow.toml", ultrasonic_rate_hz=4.0)
    run = run_episode(parse_scenario(SCENE), "dwa-impa", 0, "sensors", robot=robot, record_trajectory=False)
    assert run["robot"] == "slow.toml" and not run["collision"]
    assert run["control_steps"] == pytest.approx(run["sim_time_s"] / 0.5, abs=1)


def test_the_command_line_reads_the_configuration_and_refuses_a_bad_one(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[control]\nrate_hz = inf\n")
    scene = tmp_path / "scene.toml"
    scene.write_text(
        'name = "short"\nworld = { width = 10.0, height = 8.0 }\nstart = { x = 2.0, y = 4.0, yaw = 0.0 }\n'
        "goal = { x = 3.0, y = 4.0 }\ntime_limit = 3.0\n"
    )
    args = ["nav", "--scenario", str(scene), "--planner", "dwa-impa", "--seeds", "1", "--jobs", "1", "--quiet"]
    assert bench_main([*args, "--config", str(bad), "-o", str(tmp_path / "x")]) == 2
    assert "rate_hz" in capsys.readouterr().err
    good = tmp_path / "slow.toml"
    good.write_text('[workspace]\nx_min = 0.0\nx_max = 10.0\ny_min = 0.0\ny_max = 8.0\n[control]\nrate_hz = 2.0\n')
    assert bench_main([*args, "--config", str(good), "-o", str(tmp_path / "out")]) == 0
    runs = json.loads((tmp_path / "out" / "runs.json").read_text())
    assert runs["meta"]["robot"] == str(good) and runs["runs"][0]["robot"] == str(good)
    assert runs["runs"][0]["control_steps"] == pytest.approx(runs["runs"][0]["sim_time_s"] / 0.5, abs=1)


def _leaves(table: dict[str, Any], prefix: tuple[str, ...] = ()) -> dict[tuple[str, ...], Any]:
    out: dict[tuple[str, ...], Any] = {}
    for k, v in table.items():
        out.update(_leaves(v, (*prefix, k)) if isinstance(v, dict) else {(*prefix, k): v})
    return out


def test_the_slow_robot_is_the_one_the_hil_bench_configures_at_a_1_25_s_period():
    cfg = load_config(HERE / "slow-robot.toml")
    assert cfg.control.period == pytest.approx(1.25) and not cfg.camera.enabled
    limits = limits_for(1.25)
    robot = cfg.planning.robot
    assert (robot.v_max, robot.omega_max, robot.safety_margin) == (limits.v_max, limits.omega_max, limits.safety_margin)
    light = tomllib.loads((HERE.parent / "vcan" / "planning-light.toml").read_text())["planning"]
    planning = cfg.planning.model_dump()
    for keys, value in _leaves(light).items():
        got: Any = planning
        for k in keys:
            got = got[k]
        assert got == value, keys
