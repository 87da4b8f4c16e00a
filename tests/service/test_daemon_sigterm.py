"""`python -m robotd` as a process: SIGTERM while driving stops the wheels, sets the axes IDLE
(confirmed by the twin in the same process) and exits 0 with a summary; a bad configuration
exits 2 with one line that names the key."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.service.conftest import free_port
from tests.service.daemon_support import CORRIDOR

pytestmark = pytest.mark.timeout(120)

ROOT = Path(__file__).resolve().parents[2]


def _config(tmp_path: Path, port: int) -> Path:
    scenario = tmp_path / "corridor.toml"
    scenario.write_text(CORRIDOR)
    cfg = tmp_path / "robotd.toml"
    cfg.write_text(
        f"""
robot_id = "sigterm"
[sim]
enabled = true
scenario = "{scenario}"
[camera]
enabled = false
[zenoh]
listen = ["tcp/127.0.0.1:{port}"]
"""
    )
    return cfg


def test_sigterm_stops_the_wheels_idles_the_axes_and_exits_cleanly(tmp_path: Path) -> None:
    cfg = _config(tmp_path, free_port())
    notify_path = str(tmp_path / "notify.sock")
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(notify_path)
    sock.settimeout(1.0)
    env = {**os.environ, "NOTIFY_SOCKET": notify_path, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "robotd", "--config", str(cfg)],
        cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        seen: list[str] = []
        deadline = time.monotonic() + 60
        # driving: a STATUS line with a speed well above zero
        while time.monotonic() < deadline and proc.poll() is None:
            try:
                seen.extend(sock.recv(4096).decode().split("\n"))
            except TimeoutError:
                continue
            if any(line.startswith("STATUS=navigating") and "at 0.0" not in line and "arming" not in line for line in seen):
                break
        assert proc.poll() is None, proc.communicate()[1][-2000:]
        assert "READY=1" in seen
        time.sleep(1.0)  # well under way
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    sock.settimeout(0.2)
    try:
        while True:
            seen.extend(sock.recv(4096).decode().split("\n"))
    except (TimeoutError, OSError):
        pass
    sock.close()

    assert proc.returncode == 0, err[-3000:]
    assert "STOPPING=1" in seen
    assert "stop requested: SIGTERM" in err
    assert "motors stopped: left IDLE, right IDLE" in err  # the driver saw the heartbeats say IDLE
    assert "sim: twin axes after stop: node 0 IDLE, node 1 IDLE" in err  # and the twin agrees
    assert "outcome:            stopped" in out
    assert "Traceback" not in err


def test_bad_configuration_exits_2_with_one_line_naming_the_key(tmp_path: Path) -> None:
    cfg = tmp_path / "bad.toml"
    cfg.write_text('[sim]\nenabled = true\n[motors]\nnode_id_right = 64\n')
    proc = subprocess.run(
        [sys.executable, "-m", "robotd", "--config", str(cfg)], cwd=ROOT, capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "motors.node_id_right = 64" in lines[0] and "less than or equal to 63" in lines[0]
