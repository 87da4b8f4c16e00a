"""robotd's command line as systemd uses it: --check-config, --version, journald priorities, packaged config."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import robotd
from robotd.service import main as robotd_main
from robotd.service.journal_log import setup_logging, stream_is_journal, syslog_priority

from .conftest import free_port, wait_until

REPO = Path(__file__).resolve().parents[2]


def _run(*args: str, cwd: Path | None = None, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "robotd", *args], capture_output=True, text=True, timeout=120,
                          cwd=cwd, env=env)


def test_check_config_accepts_the_shipped_config() -> None:
    result = _run("--check-config", str(REPO / "config.toml"))
    assert result.returncode == 0, result.stderr
    assert "configuration valid" in result.stdout


def test_check_config_rejects_an_unknown_key_with_exit_2(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text((REPO / "config.toml").read_text() + "\nbogus_key = 1\n")
    result = _run("--check-config", str(bad))
    assert result.returncode == 2
    assert "bogus_key" in result.stderr and len(result.stderr.strip().splitlines()) == 1


def test_version_is_the_package_version() -> None:
    for exe in ("robotd", "robotctl", "robotd-bench", "firmware-sim"):
        path = Path(sys.executable).parent / exe
        result = subprocess.run([str(path), "--version"], capture_output=True, text=True, timeout=60)
        assert result.returncode == 0, (exe, result.stderr)
        assert result.stdout.split() == [exe, robotd.__version__], exe


def test_packaged_default_config_is_the_repository_config() -> None:
    assert robotd_main.DEFAULT_CONFIG.read_bytes() == (REPO / "config.toml").read_bytes()
    assert robotd_main.DEFAULT_CONFIG.is_relative_to(Path(robotd.__file__).parent)


def test_without_config_outside_the_repository_the_packaged_default_is_used(tmp_path: Path) -> None:
    assert robotd_main.resolve_config_path(None, cwd=tmp_path) == robotd_main.DEFAULT_CONFIG
    (tmp_path / "config.toml").write_text("robot_id = 'x'\n")
    assert robotd_main.resolve_config_path(None, cwd=tmp_path) == tmp_path / "config.toml"
    assert robotd_main.resolve_config_path("a.toml", cwd=tmp_path) == Path("a.toml")


def test_priorities() -> None:
    assert [syslog_priority(n) for n in (50, 40, 30, 20, 10, 5)] == [2, 3, 4, 6, 7, 7]
    assert syslog_priority(35) == 4  # between WARNING and ERROR rounds down to warning


def _log_from_child(tmp_path: Path, journal: bool) -> str:
    err = tmp_path / "stderr.txt"
    code = (
        "import logging, sys; from robotd.service.journal_log import setup_logging; "
        "print(setup_logging('DEBUG'), file=sys.stdout); log = logging.getLogger('robotd'); "
        "log.debug('d'); log.info('i'); log.warning('w'); log.error('e\\nsecond line')"
    )
    env = dict(os.environ)
    env.pop("JOURNAL_STREAM", None)
    with open(err, "w") as f:
        if journal:
            st = os.fstat(f.fileno())
            env["JOURNAL_STREAM"] = f"{st.st_dev}:{st.st_ino}"
        subprocess.run([sys.executable, "-c", code], stderr=f, stdout=subprocess.DEVNULL, env=env, check=True,
                       timeout=60)
    return err.read_text()


def test_journald_lines_carry_the_priority(tmp_path: Path) -> None:
    text = _log_from_child(tmp_path, journal=True)
    assert text.splitlines() == [
        "<7>DEBUG robotd: d", "<6>INFO robotd: i", "<4>WARNING robotd: w", "<3>ERROR robotd: e", "<3>second line",
    ]


def test_no_prefix_when_stderr_is_not_the_journal(tmp_path: Path) -> None:
    text = _log_from_child(tmp_path, journal=False)
    assert text.splitlines()[0] == "DEBUG robotd: d"
    assert not any(line.startswith("<") for line in text.splitlines())
    # JOURNAL_STREAM of another stream (e.g. inherited by a child whose stderr was redirected)
    with open(tmp_path / "other", "w") as f:
        assert not stream_is_journal(f, {"JOURNAL_STREAM": "1:2"})
        assert not stream_is_journal(f, {"JOURNAL_STREAM": "garbage"})
        assert setup_logging("INFO", stream=f, environ={}) is False


def _children(pid: int) -> list[int]:
    out = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        out += [int(c) for c in (task / "children").read_text().split()]
    return out


def _ignores_sigint(pid: int) -> bool:
    status = Path(f"/proc/{pid}/status").read_text()
    mask = int(next(line.split()[1] for line in status.splitlines() if line.startswith("SigIgn:")), 16)
    return bool(mask & (1 << (signal.SIGINT - 1)))


@pytest.mark.slow
def test_ctrl_c_on_the_process_group_stops_robotd_without_a_traceback(tmp_path: Path) -> None:
    """A terminal's Ctrl-C signals the whole group: the planner worker ignores it, robotd stops cleanly."""
    cfg = tmp_path / "robotd.toml"
    cfg.write_text((REPO / "config.toml").read_text().replace("tcp/127.0.0.1:7447", f"tcp/127.0.0.1:{free_port()}"))
    log = tmp_path / "robotd.log"
    with open(log, "w") as f:
        proc = subprocess.Popen([sys.executable, "-m", "robotd", "--config", str(cfg)], stdout=f, stderr=f,
                                start_new_session=True)
    try:
        assert wait_until(lambda: "READY" in log.read_text() or proc.poll() is not None, timeout=90), log.read_text()
        workers = [c for c in _children(proc.pid) if "spawn_main" in Path(f"/proc/{c}/cmdline").read_text()]
        assert workers, "no planner worker process"
        assert all(_ignores_sigint(w) for w in workers)
        assert not _ignores_sigint(proc.pid)
        time.sleep(2.0)  # let it drive and plan a while
        os.killpg(proc.pid, signal.SIGINT)
        assert proc.wait(timeout=30) == 0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    text = log.read_text()
    assert "Traceback" not in text and "KeyboardInterrupt" not in text, text[-3000:]
    assert "control cycles:" in text  # the run summary: a clean stop


def test_the_package_ships_the_config_units_and_udev_files() -> None:
    """robotd/data/ links the repository's files; a wheel holds copies (scripts/deploy-check installs one)."""
    data = Path(robotd.__file__).parent / "data"
    expected = {"config.toml", "robot.toml", "robotd.service", "firmware-sim.service", "80-can0.network",
                "80-vcan.netdev", "80-vcan.network", "sysusers-robotd.conf", "70-robotd.rules", "80-robotd-can.link"}
    assert expected <= {p.name for p in data.iterdir()}
    for name in expected:
        target = (data / name).resolve()
        assert target.is_file() and target.is_relative_to(REPO), name


def test_the_daemon_and_robotctl_run_without_the_plotting_extras() -> None:
    """matplotlib and tqdm are extras, off the robot: robotd and robotctl import and start without them."""
    code = (
        "import sys; sys.modules['matplotlib'] = None; sys.modules['tqdm'] = None\n"
        "import robotd.service.main, robotd.service.daemon, robotd.robotctl, robotd.service.recorder\n"
        "import robotd.telemetry.foxglove_live\n"
        "assert robotd.service.main.main(['--check-config', sys.argv[1]]) == 0\n"
        "assert robotd.robotctl.main(['--version']) == 0\n"
    )
    result = subprocess.run([sys.executable, "-c", code, str(REPO / "config.toml")], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr  # robotctl --version ends it with SystemExit(0)
    assert "robotctl " in result.stdout and "halted" not in result.stderr


def test_a_bad_config_under_journald_is_an_error_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("bogus_key = 1\n")
    err = tmp_path / "stderr.txt"
    env = dict(os.environ)
    with open(err, "w") as f:
        st = os.fstat(f.fileno())
        env["JOURNAL_STREAM"] = f"{st.st_dev}:{st.st_ino}"
        code = subprocess.run([sys.executable, "-m", "robotd", "--check-config", str(bad)], stderr=f,
                              stdout=subprocess.DEVNULL, env=env, timeout=120).returncode
    assert code == 2
    assert err.read_text().startswith("<3>robotd: ") and "bogus_key" in err.read_text()


def test_robotd_bench_without_its_extra_says_what_is_missing() -> None:
    code = (
        "import sys; sys.modules['matplotlib'] = None; sys.modules['tqdm'] = None\n"
        "from robotd.bench.cli import main\n"
        "assert main(['nav']) == 2\n"
        "main(['--version'])\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["robotd-bench", robotd.__version__]
    assert "pip install 'robotd[bench]'" in result.stderr
