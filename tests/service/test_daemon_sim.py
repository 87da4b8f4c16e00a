"""The daemon in-process on the simulated robot: it drives to the goal around an obstacle without
a collision and publishes state, health, obstacles, plan, ultrasonic and events over zenoh."""

from __future__ import annotations

import pytest

from robotd.service.messages import TELEMETRY
from robotd.service.recorder import iter_recording
from tests.service.conftest import free_port
from tests.service.daemon_support import SHORT_FIELD, Observer, RunningDaemon, scenario_file, sim_config

pytestmark = pytest.mark.timeout(180)


def test_daemon_reaches_the_goal_in_the_simulator_and_publishes_telemetry(tmp_path) -> None:
    port = free_port()
    cfg = sim_config(scenario_file(tmp_path, SHORT_FIELD), port, camera={"enabled": True})
    record = tmp_path / "run.mcap"
    with RunningDaemon(cfg, until_goal=True, record=record) as rd:
        obs = Observer(port, cfg.robot_id)
        try:
            assert rd.finished.wait(120), "no verdict within 120 s"
        finally:
            obs.close()
    assert rd.error is None, rd.error
    summary = rd.daemon.summary
    assert summary.outcome == "reached", summary.to_text()
    assert summary.collided is False
    assert summary.min_clearance_m is not None and summary.min_clearance_m > 0.0
    assert summary.final_goal_distance_m is not None and summary.final_goal_distance_m < 0.6
    assert summary.cycles > 20 and summary.step_ms_p50 is not None
    # the planner worker's plans were adopted in some cycles, and those are told apart
    assert 1 <= summary.adopting_cycles < summary.cycles and summary.step_ms_p99_without_adoption is not None

    # what an operator on 127.0.0.1 saw
    states = obs.of("state")
    assert states and {s["robot_id"] for s in states} == {"testbot"}
    modes = {s["mode"] for s in states}
    assert "navigating" in modes and "goal_reached" in modes
    assert all(s["goal"] == {"x": 7.5, "y": 3.0, "yaw": None, "tolerance": 0.3} for s in states if s["mode"] == "navigating")
    kinds = [e["kind"] for e in obs.events()]
    for kind in ("goal_reached",):
        assert kind in kinds, kinds
    health = obs.latest("health")
    assert health is not None
    names = {c["name"] for c in health["components"]}
    assert {"motors", "ultrasonic.front_left", "camera", "perception", "planner", "odometry", "control_loop"} <= names
    loop = next(c for c in health["components"] if c["name"] == "control_loop")
    assert loop["counters"]["cycles"] > 0 and "step_us_p50" in loop["counters"]
    assert obs.of("plan") and obs.of("obstacles") and obs.of("sensors/ultrasonic")
    assert any(o["obstacles"] for o in obs.of("obstacles")), "the obstacle on the way was never perceived"

    # the recording holds every topic, under its key
    recorded = {m.topic for m in iter_recording(record)}
    assert set(TELEMETRY) <= recorded
    events = [m.message["kind"] for m in iter_recording(record, topics=["events"])]
    assert events[0] == "started" and "ready" in events and "goal_accepted" in events and events[-1] == "shutdown"
