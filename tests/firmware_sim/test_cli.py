"""`firmware-sim` as its own process: the ports line and file, real ptys and HTTP stream from
another process, a clean exit on SIGTERM / SIGINT; in-process `main()`: config sections, clear
errors and exit codes for bad input.

python-can's `virtual` bus only works inside one process, so these tests start the twin with
``--can-interface virtual`` just to run it; the twin on a real bus is the vcan suite's job.
"""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import pytest

from firmware_sim.cli import _config_from, build_parser, main
from firmware_sim.rig import SimRig
from firmware_sim.world.random_field import resolve_scenario
from hal.ultrasonic.frame import FrameParser

START_TIMEOUT = 60.0  # [s] generous: imports on a loaded 2-core machine
EXIT_TIMEOUT = 20.0


def firmware_sim(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "firmware_sim.cli", *args],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def first_line(proc: subprocess.Popen[str]) -> str:
    assert proc.stdout is not None
    ready, _, _ = select.select([proc.stdout], [], [], START_TIMEOUT)
    if not ready:
        proc.kill()
        raise AssertionError(f"no ports line within {START_TIMEOUT} s; stderr: {proc.communicate()[1]}")
    return proc.stdout.readline()


@pytest.fixture
def running(tmp_path: Path) -> Iterator[tuple[subprocess.Popen[str], dict[str, object], Path]]:
    ports_file = tmp_path / "run" / "ports.json"
    proc = firmware_sim(
        "--scenario", "env1", "--can-interface", "virtual", "--can-channel", "cli-test", "--seed", "3",
        "--ports-file", str(ports_file), "--link-dir", str(tmp_path / "links"), "--fault", "serial_stop:right",
    )
    try:
        line = first_line(proc)
        assert line, f"the process ended: {proc.communicate()[1]}"
        yield proc, json.loads(line), tmp_path
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def test_prints_where_its_ptys_and_stream_are_and_exits_cleanly_on_sigterm(
    running: tuple[subprocess.Popen[str], dict[str, object], Path],
) -> None:
    proc, ports, tmp = running
    assert ports["schema"] == "firmware-sim/ports/1" and ports["scenario"] == "env1"
    assert ports["can"] == {"interface": "virtual", "channel": "cli-test", "node_ids": [0, 1]}
    assert json.loads((tmp / "run" / "ports.json").read_text()) == ports
    sonars = ports["ultrasonic"]
    assert isinstance(sonars, dict) and sorted(sonars) == ["front_left", "front_right", "left", "right"]
    assert all(sonars[n] == str(tmp / "links" / n) and os.path.islink(sonars[n]) for n in sonars)

    # the ptys stream frames to another process; the sensor faulted from the command line is silent
    fds = {name: os.open(path, os.O_RDONLY | os.O_NOCTTY | os.O_NONBLOCK) for name, path in sonars.items()}
    received = {name: b"" for name in fds}
    try:
        end = time.monotonic() + 0.6
        while (left := end - time.monotonic()) > 0:
            for fd in select.select(list(fds.values()), [], [], left)[0]:
                name = next(n for n, f in fds.items() if f == fd)
                received[name] += os.read(fd, 4096)
    finally:
        for fd in fds.values():
            os.close(fd)
    for name in ("front_left", "front_right", "left"):
        parser = FrameParser()
        assert len(parser.feed(received[name])) >= 3 and parser.counters["bad_checksum"] == 0, name
    assert received["right"] == b""

    url = ports["camera_url"]
    assert isinstance(url, str) and url.startswith("http://127.0.0.1:")
    with urllib.request.urlopen(url.replace("/stream", "/snapshot.jpg"), timeout=10) as reply:
        assert reply.status == 200 and reply.read()[:2] == b"\xff\xd8"

    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=EXIT_TIMEOUT)
    assert proc.returncode == 0, err
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["schema"] == "firmware-sim/summary/1" and summary["collided"] is False
    assert summary["time"] > 0.0 and len(summary["pose"]) == 3
    assert [f["fault"] for f in summary["faults"]] == ["serial_stop:right"]
    assert "SIGTERM: stopping" in err and "rig stopped" in err
    assert not (tmp / "run" / "ports.json").exists()
    assert not any(os.path.lexists(p) for p in sonars.values())  # links removed with the ptys


def test_sigint_stops_it_too(running: tuple[subprocess.Popen[str], dict[str, object], Path]) -> None:
    proc, _, _ = running
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=EXIT_TIMEOUT)
    assert proc.returncode == 0, err
    assert "SIGINT: stopping" in err


def test_config_sections_shape_the_twin(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    config = tmp_path / "robotd.toml"
    config.write_text(
        '[service]\nanything = "ignored"\n\n'
        '[motors]\ninterface = "virtual"\nchannel = "from-config"\nnode_id_left = 7\nnode_id_right = 8\n\n'
        '[[ultrasonic.sensors]]\nname = "front"\nmount = { x = 0.375, y = 0.0 }\n'
    )
    status = main(["--scenario", "random:5:1.0", "--config", str(config), "--no-camera", "--duration", "0.3"])
    assert status == 0
    ports, summary = (json.loads(line) for line in capsys.readouterr().out.splitlines())
    assert ports["can"] == {"interface": "virtual", "channel": "from-config", "node_ids": [7, 8]}
    assert list(ports["ultrasonic"]) == ["front"] and ports["camera_url"] is None
    assert ports["scenario"].startswith("random") and summary["schema"] == "firmware-sim/summary/1"
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # handlers restored


def test_heartbeat_encoder_and_watchdog_periods_shape_the_twin() -> None:
    args = build_parser().parse_args(["--scenario", "env1", "--heartbeat-period", "0.5", "--axis-watchdog", "2",
                                      "--encoder-period", "0.05",
                                      "--can-interface", "virtual", "--can-channel", "cli-twin", "--no-camera"])
    config = _config_from(args)
    assert (config.heartbeat_period, config.encoder_period, config.axis_watchdog) == (0.5, 0.05, 2.0)
    with SimRig(resolve_scenario("env1"), config) as rig:
        assert rig._odrive is not None
        twin = rig._odrive.config
        assert (twin.heartbeat_period, twin.encoder_period, twin.watchdog_timeout) == (0.5, 0.05, 2.0)


@pytest.mark.parametrize(
    ("args", "status", "message"),
    [
        (["--scenario", "no_such_scenario"], 2, "no_such_scenario"),
        (["--scenario", "env1", "--fault", "can_loss=7"], 2, "fraction in [0, 1]"),
        (["--scenario", "env1", "--fault", "serial_stop:rear"], 2, "no ultrasonic sensor 'rear'"),
        (["--scenario", "env1", "--camera-fps", "500"], 2, "--camera-fps"),
        (["--scenario", "env1", "--heartbeat-period", "0"], 2, "--heartbeat-period"),
        (["--scenario", "env1", "--ultrasonic-rate", "0"], 2, "--ultrasonic-rate"),
        (["--scenario", "env1", "--can-interface", "socketcan", "--can-channel", "nosuchcan0"], 1, "cannot start"),
        (["--scenario", "env1", "--can-interface", "nosuchinterface"], 1, "cannot start"),
    ],
)
def test_bad_input_exits_with_a_clear_message(
    args: list[str], status: int, message: str, caplog: pytest.LogCaptureFixture, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main([*args, "--no-camera"]) == status
    assert message in caplog.text
    assert capsys.readouterr().out == ""  # nothing claims to be running


def test_bad_config_names_the_section_and_key(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    config = tmp_path / "robotd.toml"
    config.write_text("[motors]\nnode_id_right = 64\n")
    assert main(["--scenario", "env1", "--config", str(config)]) == 2
    assert "[motors] node_id_right" in caplog.text and str(config) in caplog.text


def test_bad_duration_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["--scenario", "env1", "--duration", "-1"])
    assert exit_info.value.code == 2
    assert "--duration must be > 0" in capsys.readouterr().err


def test_the_ultrasonic_rate_shapes_the_sensor_twin() -> None:
    args = build_parser().parse_args(["--scenario", "env1", "--ultrasonic-rate", "4",
                                      "--can-interface", "virtual", "--can-channel", "cli-sonar", "--no-camera"])
    config = _config_from(args)
    assert config.ultrasonic_rate_hz == 4.0
    assert _config_from(build_parser().parse_args(["--scenario", "env1"])).ultrasonic_rate_hz == 10.0  # the A02YYUW's
