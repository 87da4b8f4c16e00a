"""robotd's command line as systemd uses it: --check-config, --version, journald priorities, packaged config."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import robotd
from robotd.service import main as robotd_main
from robotd.service.journal_log import setup_logging, stream_is_journal, syslog_priority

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
