"""Shared fixtures of the service tests: free ports on 127.0.0.1 and zenoh sessions that get closed."""

from __future__ import annotations

import socket
import time
from collections.abc import Callable, Iterator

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
