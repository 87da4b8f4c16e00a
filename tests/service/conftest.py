"""Shared fixtures of the service tests: free ports on 127.0.0.1, zenoh sessions that get closed,
and a fresh robotd state directory for every test (so one test's e-stop latch never leaks into the
next: ``$STATE_DIRECTORY`` points into the test's tmp_path, daemons started as subprocesses inherit it)."""

from __future__ import annotations

import socket
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import zenoh


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_until(condition: Callable[[], bool], timeout: float = 5.0, poll: float = 0.02) -> bool:
    """Poll ``condition`` until it holds or ``timeout`` seconds pass (a bound, not an assertion)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(poll)
    return condition()


@pytest.fixture
def port() -> int:
    return free_port()


@pytest.fixture
def sessions() -> Iterator[list[zenoh.Session]]:
    """Append sessions to this list; they are closed after the test, newest first."""
    opened: list[zenoh.Session] = []
    yield opened
    for s in reversed(opened):
        if not s.is_closed():
            s.close()


@pytest.fixture(autouse=True)
def state_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """This test's robotd state directory (``$STATE_DIRECTORY``; XDG_STATE_HOME also isolated)."""
    path = tmp_path / "robotd-state"
    monkeypatch.setenv("STATE_DIRECTORY", str(path))
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path / "xdg-state"))
    return path
