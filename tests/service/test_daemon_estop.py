"""The e-stop as a safety device, on the running daemon and the twin, through the real paths.

- cmd/estop with a malformed body (raw bytes on the real zenoh query) stops and latches; the reply
  says the body was malformed, an event says so too.
- an Estop frame from another node on the CAN bus latches the e-stop: robotd never clears the
  axes' ESTOP_REQUESTED by itself; only cmd/resume releases it.
- the latch is persisted in the state directory and survives a restart; the shipped demo still
  drives on a fresh start.
- after an unclean exit (SIGKILL of a real `python -m robotd`) the next robotd comes up disarmed
  and says why; ``safety.after_unclean_exit = "continue"`` drives as before.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import can
import pytest
import zenoh

from robotd.service.safety_state import ESTOP_FILE, RUN_FILE
from tests.service.conftest import free_port
from tests.service.daemon_support import CORRIDOR, Observer, RunningDaemon, moving, scenario_file, sim_config, wait_for

pytestmark = pytest.mark.timeout(240)

ROOT = Path(__file__).resolve().parents[2]
ESTOP_CMD = 0x02  # ODrive CAN Simple Estop


def _mode(obs: Observer) -> str | None:
    s = obs.latest("state")
    return None if s is None else s["mode"]


def _still(obs: Observer) -> bool:
    s = obs.latest("state")
    return s is not None and abs(s["velocity"]["v"]) < 0.03 and s["wheel_command"] == {"left": 0.0, "right": 0.0}


def _raw_query(obs: Observer, name: str, body: bytes) -> dict:
    """A command query with an arbitrary body (not JSON-encoded by the client helper)."""
    replies = list(obs.session.get(f"robot/{obs.robot_id}/cmd/{name}", payload=body,
                                   encoding=zenoh.Encoding.APPLICATION_JSON, timeout=5.0))
    oks = [r.ok for r in replies if r.ok is not None]
    assert oks, f"no reply to cmd/{name}"
    return json.loads(oks[0].payload.to_bytes())


@pytest.mark.parametrize("name", ["estop", "stop"])
def test_a_malformed_estop_or_stop_still_stops_the_robot(tmp_path: Path, state_dir: Path, name: str) -> None:
    port = free_port()
    cfg = sim_config(scenario_file(tmp_path, CORRIDOR), port)
    with RunningDaemon(cfg):
        obs = Observer(port, cfg.robot_id)
        try:
            assert wait_for(lambda: moving(obs)), "the robot never started driving"
            reply = _raw_query(obs, name, b'{"reason": 5, "\xff": garbage')
            assert reply["status"] == "accepted", reply
            assert "body malformed" in reply["reason"], reply
            want = "estop" if name == "estop" else "stopped"
            assert wait_for(lambda: _mode(obs) == want and _still(obs)), obs.latest("state")
            kind = "estop" if name == "estop" else "stopped"
            assert wait_for(lambda: any((e["data"].get("malformed") or "").startswith("body malformed")
                                        for e in obs.events(kind)))
            assert (state_dir / ESTOP_FILE).exists() == (name == "estop")
        finally:
            obs.close()


def test_an_estop_frame_from_another_bus_node_latches_until_resume(tmp_path: Path, state_dir: Path) -> None:
    port = free_port()
    cfg = sim_config(scenario_file(tmp_path, CORRIDOR), port)
    with RunningDaemon(cfg) as rd:
        obs = Observer(port, cfg.robot_id)
        interface, channel = rd.rig.can_bus
        bus = can.Bus(interface=interface, channel=channel)  # a safety controller on the same bus
        try:
            assert wait_for(lambda: moving(obs)), "the robot never started driving"
            bus.send(can.Message(arbitration_id=cfg.motors.node_id_left << 5 | ESTOP_CMD, data=b"", is_extended_id=False))
            assert wait_for(lambda: _mode(obs) == "estop" and _still(obs)), obs.latest("state")
            assert wait_for(lambda: any(e["data"].get("source") == "bus" for e in obs.events("estop")))
            latch = json.loads((state_dir / ESTOP_FILE).read_text())
            assert latch["latched"] and latch["source"] == "bus"
            # the old recovery cleared ESTOP_REQUESTED after 1.33 s: now, 3 s later, still latched
            n = len(obs.of("state"))
            assert wait_for(lambda: len(obs.of("state")) >= n + 30)
            assert _mode(obs) == "estop" and _still(obs)
            axes = rd.rig.odrive.snapshot()["axes"]
            assert axes[cfg.motors.node_id_left]["state"] == "IDLE"
            assert not rd.daemon.motors.counters.get("recovery_attempts")
            refused = obs.command("goal", {"x": 12.0, "y": 3.0})
            assert refused is not None and refused.status == "rejected"

            assert (r := obs.command("resume")) is not None and r.status == "accepted"
            assert not (state_dir / ESTOP_FILE).exists()
            again = obs.command("goal", {"x": 12.0, "y": 3.0})
            assert again is not None and again.status == "accepted", again
            assert wait_for(lambda: moving(obs)), "did not drive again after resume + goal"
        finally:
            bus.shutdown()
            obs.close()
    assert rd.error is None


def test_the_latch_survives_a_restart_and_only_resume_releases_it(tmp_path: Path, state_dir: Path) -> None:
    port = free_port()
    cfg = sim_config(scenario_file(tmp_path, CORRIDOR), port)
    with RunningDaemon(cfg):
        obs = Observer(port, cfg.robot_id)
        try:
            assert wait_for(lambda: moving(obs))
            assert (r := obs.command("estop", {"reason": "person in the aisle"})) is not None and r.status == "accepted"
            assert wait_for(lambda: _mode(obs) == "estop")
        finally:
            obs.close()
    assert (state_dir / ESTOP_FILE).exists() and not (state_dir / RUN_FILE).exists()  # clean stop, latch kept

    port = free_port()
    cfg = sim_config(scenario_file(tmp_path, CORRIDOR), port)
    with RunningDaemon(cfg) as rd:
        obs = Observer(port, cfg.robot_id)
        try:
            assert wait_for(lambda: _mode(obs) == "estop"), obs.latest("state")
            assert "person in the aisle" in obs.latest("state")["reason"]
            assert rd.daemon.goal is None  # the scenario goal was not taken
            n = len(obs.of("state"))
            assert wait_for(lambda: len(obs.of("state")) >= n + 20)
            assert _mode(obs) == "estop" and _still(obs)
            assert all(a["state"] == "IDLE" for a in rd.rig.odrive.snapshot()["axes"].values())
            assert (r := obs.command("goal", {"x": 12.0, "y": 3.0})) is not None and r.status == "rejected"
            assert (r := obs.command("resume")) is not None and r.status == "accepted"
            assert (r := obs.command("goal", {"x": 12.0, "y": 3.0})) is not None and r.status == "accepted"
            assert wait_for(lambda: moving(obs))
        finally:
            obs.close()
    assert rd.error is None


def _process_config(tmp_path: Path, port: int, extra: str = "") -> Path:
    scenario = tmp_path / "corridor.toml"
    scenario.write_text(CORRIDOR)
    cfg = tmp_path / "robotd.toml"
    cfg.write_text(f"""
robot_id = "crash"
[sim]
enabled = true
scenario = "{scenario}"
[camera]
enabled = false
[zenoh]
listen = ["tcp/127.0.0.1:{port}"]
commands_enabled = true
{extra}
""")
    return cfg


def _sigkill_while_driving(cfg: Path, port: int) -> None:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "robotd", "--config", str(cfg)], cwd=ROOT, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        obs = None
        while obs is None and time.monotonic() < deadline:
            try:
                obs = Observer(port, "crash")
            except Exception:
                time.sleep(0.3)
        assert obs is not None, "robotd did not come up"
        try:
            assert wait_for(lambda: moving(obs), 60), "robotd never drove"
        finally:
            obs.close()
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)


@pytest.mark.parametrize("policy", ["disarmed", "continue"])
def test_after_sigkill_robotd_comes_up_disarmed_and_says_why(tmp_path: Path, state_dir: Path, policy: str) -> None:
    port = free_port()
    _sigkill_while_driving(_process_config(tmp_path, port), port)
    assert (state_dir / RUN_FILE).exists(), "the run marker of the killed robotd is gone"

    port = free_port()
    cfg = sim_config(scenario_file(tmp_path, CORRIDOR), port, robot_id="crash",
                     safety={"after_unclean_exit": policy})
    with RunningDaemon(cfg) as rd:
        obs = Observer(port, cfg.robot_id)
        try:
            if policy == "continue":
                assert wait_for(lambda: moving(obs)), "after_unclean_exit = continue should drive"
                return
            assert wait_for(lambda: _mode(obs) == "idle" and "disarmed after a restart" in obs.latest("state")["reason"])
            assert rd.daemon.restart_hold and rd.daemon.goal is None
            n = len(obs.of("state"))
            assert wait_for(lambda: len(obs.of("state")) >= n + 25)
            assert _still(obs) and all(a["state"] == "IDLE" for a in rd.rig.odrive.snapshot()["axes"].values())
            assert (r := obs.command("goal", {"x": 12.0, "y": 3.0})) is not None and r.status == "accepted"
            assert wait_for(lambda: moving(obs)), "an operator's goal ends the hold"
        finally:
            obs.close()
    assert rd.error is None
    assert not (state_dir / RUN_FILE).exists()  # this run stopped cleanly
