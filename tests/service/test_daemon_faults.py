"""Safety behaviour of the running daemon on the simulated robot, through the real paths: zenoh
commands on 127.0.0.1, the twin's faults (a silent CAN node, a sensor that stops sending)."""

from __future__ import annotations

import time

import pytest

from tests.service.conftest import free_port
from tests.service.daemon_support import CORRIDOR, Observer, RunningDaemon, moving, scenario_file, sim_config, wait_for

pytestmark = pytest.mark.timeout(240)


def _mode(obs: Observer) -> str | None:
    s = obs.latest("state")
    return None if s is None else s["mode"]


def _still(obs: Observer) -> bool:
    s = obs.latest("state")
    return s is not None and abs(s["velocity"]["v"]) < 0.03 and s["wheel_command"] == {"left": 0.0, "right": 0.0}


def _twin_states(rd: RunningDaemon) -> list[str]:
    return [a["state"] for a in rd.rig.odrive.snapshot()["axes"].values()]


def test_estop_latches_until_resume(tmp_path) -> None:
    port = free_port()
    cfg = sim_config(scenario_file(tmp_path, CORRIDOR), port)
    with RunningDaemon(cfg) as rd:
        obs = Observer(port, cfg.robot_id)
        try:
            assert wait_for(lambda: moving(obs)), "the robot never started driving"
            reply = obs.command("estop", {"reason": "test"})
            assert reply is not None and reply.status == "accepted", reply
            assert wait_for(lambda: _mode(obs) == "estop" and _still(obs))
            assert _twin_states(rd) == ["IDLE", "IDLE"]  # the axes disarmed on the Estop frames

            refused = obs.command("goal", {"x": 12.0, "y": 3.0})
            assert refused is not None and refused.status == "rejected" and "e-stop latched" in refused.reason
            assert wait_for(lambda: any(e["data"].get("command") == "goal" for e in obs.events("command_rejected")))
            n_states = len(obs.of("state"))
            assert wait_for(lambda: len(obs.of("state")) >= n_states + 10)  # a second later: still latched
            assert _mode(obs) == "estop" and _twin_states(rd) == ["IDLE", "IDLE"]

            resumed = obs.command("resume")
            assert resumed is not None and resumed.status == "accepted"
            assert wait_for(lambda: _mode(obs) == "idle")
            assert obs.events("resumed")
            again = obs.command("goal", {"x": 12.0, "y": 3.0})
            assert again is not None and again.status == "accepted", again
            assert wait_for(lambda: moving(obs)), "the robot did not drive again after resume + goal"
            assert _twin_states(rd) == ["CLOSED_LOOP_CONTROL", "CLOSED_LOOP_CONTROL"]
        finally:
            obs.close()
    assert rd.error is None


@pytest.mark.parametrize("action", ["stop", "slow"])
def test_stale_ultrasonic_sensor_slows_or_stops_the_robot(tmp_path, action: str) -> None:
    port = free_port()
    cap = 0.12
    cfg = sim_config(
        scenario_file(tmp_path, CORRIDOR),
        port,
        safety={"ultrasonic": {"max_age": 0.5, "action": action, "speed_cap": cap}},
    )
    with RunningDaemon(cfg) as rd:
        obs = Observer(port, cfg.robot_id)
        try:
            assert wait_for(lambda: moving(obs))
            rd.rig.set_serial_fault("front_left", stopped=True)
            assert wait_for(lambda: any(e["data"].get("component") == "ultrasonic.front_left" for e in obs.events("sensor_stale")))
            if action == "stop":
                assert wait_for(lambda: _mode(obs) == "braking" and _still(obs))
                assert "ultrasonic.front_left stale" in obs.latest("state")["reason"]
            else:
                # slowed, not stopped: the command ramps down to the cap and the robot keeps going
                def capped(s: dict) -> bool:
                    return max(abs(s["wheel_command"]["left"]), abs(s["wheel_command"]["right"])) <= cap + 1e-9

                assert wait_for(lambda: len(obs.of("state")) > 10 and all(capped(s) for s in obs.of("state")[-10:]))
                assert wait_for(lambda: 0.03 < obs.latest("state")["velocity"]["v"] <= cap + 0.02)
                assert "speed capped at 0.12 m/s" in obs.latest("state")["reason"]
                assert obs.latest("state")["mode"] == "navigating"
            assert wait_for(lambda: any(
                c["name"] == "ultrasonic.front_left" and c["state"] == "stale" for c in obs.latest("health")["components"]))

            rd.rig.set_serial_fault("front_left", stopped=False)
            assert wait_for(lambda: obs.events("sensor_recovered"))
            assert wait_for(lambda: moving(obs)), "the robot did not speed up again"
        finally:
            obs.close()
    assert rd.error is None


def _quick_recovery_config(tmp_path, port: int):
    """The corridor, with a motor fault re-armed 0.5 s after it clears (retries every second)."""
    return sim_config(
        scenario_file(tmp_path, CORRIDOR), port, safety={"motor_fault": {"recovery_delay": 0.5, "retry_interval": 1.0}}
    )


def test_heartbeat_loss_stops_and_reports_then_recovers(tmp_path) -> None:
    port = free_port()
    cfg = _quick_recovery_config(tmp_path, port)
    with RunningDaemon(cfg) as rd:
        obs = Observer(port, cfg.robot_id)
        try:
            assert wait_for(lambda: moving(obs))
            driver = rd.daemon.motors.driver
            rd.rig.set_can_silent("left", True)
            assert wait_for(lambda: any("heartbeat lost: left" in e["message"] for e in obs.events("fault")))
            assert wait_for(lambda: _mode(obs) == "fault" and _still(obs))
            assert "heartbeat lost: left" in obs.latest("state")["reason"]
            assert wait_for(lambda: max(map(abs, rd.rig.truth().wheel_speeds)) < 0.02)  # truly stopped
            assert wait_for(lambda: next(c for c in obs.latest("health")["components"] if c["name"] == "motors")["state"] == "fault")
            # the node that still talks was stopped: its velocity setpoint is zero
            right = rd.rig.odrive.snapshot()["axes"][1]
            assert right["input_vel"] == 0.0

            rd.rig.set_can_silent("left", False)
            assert wait_for(lambda: obs.events("fault_cleared"), 45), "no recovery after the node came back"
            assert wait_for(lambda: moving(obs)), "the robot did not drive again after the recovery"

            def motor_counters() -> dict:
                return next(c for c in obs.latest("health")["components"] if c["name"] == "motors")["counters"]

            # re-configured in place (the node may have rebooted: deactivate, cleanup, configure the
            # same driver), then re-armed
            assert wait_for(lambda: motor_counters().get("supervisor.recoveries", 0) >= 1)
            assert motor_counters().get("supervisor.reconfigures", 0) >= 1
            assert rd.daemon.motors.driver is driver
            assert _twin_states(rd) == ["CLOSED_LOOP_CONTROL", "CLOSED_LOOP_CONTROL"]
        finally:
            obs.close()
    assert rd.error is None


def test_a_rebooted_motor_controller_does_not_move_the_odometry(tmp_path) -> None:
    """A node that falls silent while the robot stands, reboots (its encoder counts start from
    zero) and comes back: the odometry stays where the robot stands (HIL r44 jumped 20 m), and
    the daemon re-arms for the next goal."""
    port = free_port()
    cfg = _quick_recovery_config(tmp_path, port)
    with RunningDaemon(cfg) as rd:
        obs = Observer(port, cfg.robot_id)
        try:
            odometry = rd.daemon.odometry
            assert wait_for(lambda: moving(obs))
            assert wait_for(lambda: odometry.distance > 1.5)  # [m] well past the jump test's max_step
            assert obs.command("stop").status == "accepted"
            assert wait_for(lambda: _still(obs) and max(map(abs, rd.rig.truth().wheel_speeds)) < 0.005)
            standing = odometry.pose
            rd.rig.set_can_silent("left", True)
            assert wait_for(lambda: any("heartbeat lost: left" in e["message"] for e in obs.events("fault")))
            # a reboot takes longer than the heartbeat timeout (an ODrive's about a second); one
            # that came back sooner would be no new epoch, only the odometry's jump test guards that
            time.sleep(2.0 * cfg.motors.heartbeat_timeout)
            rd.rig.reboot_can_node("left")
            rd.rig.set_can_silent("left", False)
            assert wait_for(lambda: rd.daemon.motors.state().left.position_epoch == 1)
            updates = odometry.counters["updates"]
            assert wait_for(lambda: odometry.counters["updates"] >= updates + 5)  # readings of the new epoch
            assert odometry.pose == pytest.approx(standing, abs=0.01)
            assert odometry.counters["jumps"] == 0 and odometry.counters["rebases"] >= 1
            assert obs.command("goal", {"x": 12.0, "y": 3.0}).status == "accepted"
            assert wait_for(lambda: obs.events("fault_cleared"), 45), "no recovery after the node came back"
            assert wait_for(lambda: moving(obs)), "the robot did not drive again after the recovery"
            # re-configured, not only re-armed: the rebooted node came up in its power-up control mode
            assert rd.daemon.motors.counters["reconfigures"] >= 1
        finally:
            obs.close()
    assert rd.error is None
