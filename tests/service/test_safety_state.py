"""The persisted e-stop latch and run marker on a real directory: resolution order, atomic files,
fail-safe reading of a damaged latch, release only by an explicit call."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from robotd.service.safety_state import ESTOP_FILE, RUN_FILE, EstopSource, SafetyState, resolve_state_dir


def test_resolution_order(tmp_path: Path) -> None:
    env = {"STATE_DIRECTORY": "/var/lib/robotd:/var/lib/other", "XDG_STATE_HOME": "/x", "HOME": "/home/u"}
    assert resolve_state_dir(str(tmp_path), env) == tmp_path
    assert resolve_state_dir(None, env) == Path("/var/lib/robotd")
    assert resolve_state_dir(None, {"XDG_STATE_HOME": "/x", "HOME": "/home/u"}) == Path("/x/robotd")
    assert resolve_state_dir(None, {"HOME": "/home/u"}) == Path("/home/u/.local/state/robotd")


def test_latch_persists_until_released(tmp_path: Path) -> None:
    st = SafetyState(tmp_path / "state")
    st.open()
    assert not st.latched and not st.previous_unclean
    assert oct((tmp_path / "state").stat().st_mode & 0o777) == oct(0o700)
    assert st.engage("bumper", EstopSource.OPERATOR)
    assert not st.engage("again", EstopSource.BUS)  # already latched: the first reason stays
    data = json.loads((tmp_path / "state" / ESTOP_FILE).read_text())
    assert data["latched"] and data["reason"] == "bumper" and data["source"] == "operator"
    assert not [p for p in (tmp_path / "state").iterdir() if p.name.endswith(".tmp")]

    again = SafetyState(tmp_path / "state")  # the next run
    again.open()
    assert again.latch is not None and again.latch.reason == "bumper" and again.latch.source is EstopSource.OPERATOR
    released = again.release()
    assert released is not None and not (tmp_path / "state" / ESTOP_FILE).exists()
    third = SafetyState(tmp_path / "state")
    third.open()
    assert not third.latched


@pytest.mark.parametrize("body", [b"", b"{not json", b"[1]", b'{"latched": true, "source": "martians"}', b"\xff\xfe"])
def test_a_damaged_latch_file_counts_as_latched(tmp_path: Path, body: bytes) -> None:
    (tmp_path / ESTOP_FILE).write_bytes(body)
    st = SafetyState(tmp_path)
    st.open()
    assert st.latch is not None and "treated as latched" in st.latch.reason


def test_run_marker_tells_an_unclean_exit(tmp_path: Path) -> None:
    first = SafetyState(tmp_path)
    first.open()
    first.mark_running()
    assert (tmp_path / RUN_FILE).exists()
    crashed = SafetyState(tmp_path)  # the first never called mark_clean_exit: a crash
    crashed.open()
    assert crashed.previous_unclean and crashed.previous_run.get("pid") == os.getpid()
    crashed.mark_running()
    crashed.mark_clean_exit()
    fresh = SafetyState(tmp_path)
    fresh.open()
    assert not fresh.previous_unclean


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes anywhere")
def test_an_unwritable_directory_is_refused_and_a_failed_write_still_latches(tmp_path: Path) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        with pytest.raises(PermissionError):
            SafetyState(ro).open()
        st = SafetyState(ro)
        assert st.engage("x", EstopSource.OPERATOR)  # cannot persist, but latched in memory
        assert st.latched and st.write_errors == 1
    finally:
        ro.chmod(0o700)
