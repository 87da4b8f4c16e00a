"""A recording survives its daemon: robotd (a real process, [recording] on) killed with SIGKILL.

The file it leaves has no summary and no footer; `iter_recording` (mcap's own stream reader, read to
the last whole record) and `robotctl plot` open it, `robotctl recover` rewrites it complete, and it holds the robot's state up to at most
one second before the kill (the recorder closes its chunk every flush_interval = 0.5 s).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader

from robotd import robotctl
from robotd.service.recorder import iter_recording

from .conftest import free_port, wait_until
from .daemon_support import Observer

CONFIG = """
robot_id = "crashbot"

[sim]
enabled = true
scenario = "env1"
seed = 0

[camera]
enabled = false

[zenoh]
mode = "peer"
listen = ["tcp/127.0.0.1:{port}"]

[recording]
enabled = true
dir = "{dir}"
flush_interval = 0.5
"""


@pytest.mark.slow
def test_sigkill_loses_at_most_the_last_second(tmp_path: Path) -> None:
    port = free_port()
    rec_dir = tmp_path / "rec"
    cfg = tmp_path / "robotd.toml"
    cfg.write_text(CONFIG.format(port=port, dir=rec_dir))
    log = open(tmp_path / "robotd.log", "w")  # noqa: SIM115 (closed in the finally below)
    proc = subprocess.Popen([sys.executable, "-m", "robotd", "--config", str(cfg)], stdout=log, stderr=log,
                            cwd=tmp_path)
    observer = None
    try:
        assert wait_until(lambda: rec_dir.is_dir() and any(rec_dir.glob("*.mcap")), timeout=60), \
            (tmp_path / "robotd.log").read_text()
        observer = Observer(port, "crashbot")
        assert wait_until(lambda: len(observer.of("state")) >= 40, timeout=60), "no state from the daemon"
        last_seen = observer.latest("state")
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        log.close()
        if observer is not None:
            observer.close()
    assert proc.returncode == -signal.SIGKILL
    assert last_seen is not None
    (path,) = rec_dir.glob("*.mcap")
    # no summary: what a crash leaves (so the check below can fail); mcap raises several types for it
    with open(path, "rb") as f, pytest.raises(Exception):  # noqa: B017
        list(make_reader(f).iter_messages())
    states = [r.message for r in iter_recording(path, topics=["state"])]
    assert states, "nothing readable in the crashed recording"
    lost_s = (last_seen["stamp_ns"] - states[-1]["stamp_ns"]) / 1e9
    print(f"SIGKILL: {len(states)} states recorded, the last {lost_s:.2f} s before the last one published lost"
          f" (cycle {states[-1]['cycle']} of {last_seen['cycle']})")
    assert lost_s <= 1.0
    cycles = [s["cycle"] for s in states]
    assert cycles == sorted(cycles) and len(set(cycles)) == len(cycles)
    png = tmp_path / "crash.png"
    assert robotctl.main(["plot", str(path), "-o", str(png)]) == 0
    assert png.stat().st_size > 10_000
    # robotctl recover: a complete, indexed copy that mcap's plain reader opens
    fixed = tmp_path / "fixed.mcap"
    assert robotctl.main(["recover", str(path), "-o", str(fixed)]) == 0
    with open(fixed, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        recovered = [m for _s, c, m in reader.iter_messages() if c.topic == "robot/crashbot/state"]
        assert {m.name for m in reader.iter_metadata()} >= {"robotd", "config", "robot_description"}
    assert len(recovered) == len(states)
    assert any(c.topic == "robot/crashbot/foxglove/tf" for c in summary.channels.values())
