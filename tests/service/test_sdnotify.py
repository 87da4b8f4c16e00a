"""sd_notify against a real AF_UNIX datagram socket, in both address forms."""

from __future__ import annotations

import os
import socket
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest

from robotd.service.sdnotify import Notifier, Watchdog, watchdog_interval


def _receive(sock: socket.socket) -> list[bytes]:
    """Every datagram waiting on ``sock``."""
    out = []
    sock.setblocking(False)
    while True:
        try:
            out.append(sock.recv(4096))
        except BlockingIOError:
            return out


@pytest.fixture(params=["path", "abstract"])
def notify_socket(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[tuple[socket.socket, str]]:
    """A bound datagram socket and the NOTIFY_SOCKET value that names it."""
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    if request.param == "path":
        path = str(tmp_path / "notify.sock")
        sock.bind(path)
        name = path
    else:
        abstract = f"robotd-test-{uuid.uuid4().hex}"
        sock.bind(b"\0" + abstract.encode())
        name = "@" + abstract
    yield sock, name
    sock.close()


def test_messages_arrive_one_datagram_each(notify_socket: tuple[socket.socket, str]) -> None:
    sock, name = notify_socket
    with Notifier({"NOTIFY_SOCKET": name}) as n:
        assert n.enabled
        assert n.ready("HAL configured")
        assert n.status("navigating to (3.0, 4.0)")
        assert n.watchdog()
        assert n.stopping()
    assert _receive(sock) == [
        b"READY=1\nSTATUS=HAL configured",
        b"STATUS=navigating to (3.0, 4.0)",
        b"WATCHDOG=1",
        b"STOPPING=1",
    ]
    assert n.sent == 4 and n.errors == 0


def test_status_newlines_cannot_inject_fields(notify_socket: tuple[socket.socket, str]) -> None:
    sock, name = notify_socket
    Notifier({"NOTIFY_SOCKET": name}).status("line one\nREADY=1")
    assert _receive(sock) == [b"STATUS=line one READY=1"]


def test_no_notify_socket_is_a_no_op() -> None:
    n = Notifier({})
    assert not n.enabled
    assert not n.ready() and not n.watchdog()
    assert n.sent == 0 and n.errors == 0


def test_relative_notify_socket_is_ignored() -> None:
    assert not Notifier({"NOTIFY_SOCKET": "relative/path"}).enabled


def test_vanished_socket_is_counted_not_raised(tmp_path: Path) -> None:
    n = Notifier({"NOTIFY_SOCKET": str(tmp_path / "gone.sock")})
    assert n.enabled
    assert not n.watchdog()
    assert not n.status("x")
    assert n.errors == 2 and n.sent == 0


@pytest.mark.parametrize(
    ("env", "expected"),
    [
        ({"WATCHDOG_USEC": "2000000"}, 1.0),
        ({"WATCHDOG_USEC": "2000000", "WATCHDOG_PID": str(os.getpid())}, 1.0),
        ({"WATCHDOG_USEC": "2000000", "WATCHDOG_PID": str(os.getpid() + 1)}, None),
        ({"WATCHDOG_USEC": "2000000", "WATCHDOG_PID": "junk"}, None),
        ({"WATCHDOG_USEC": "0"}, None),
        ({"WATCHDOG_USEC": "-5"}, None),
        ({"WATCHDOG_USEC": "soon"}, None),
        ({}, None),
    ],
)
def test_watchdog_interval_is_half_of_watchdog_usec(env: dict[str, str], expected: float | None) -> None:
    assert watchdog_interval(env) == expected


def test_watchdog_pings_at_its_interval_and_stops_when_the_loop_is_late(
    notify_socket: tuple[socket.socket, str],
) -> None:
    sock, name = notify_socket
    env = {"NOTIFY_SOCKET": name, "WATCHDOG_USEC": "1000000", "WATCHDOG_PID": str(os.getpid())}
    wd = Watchdog.from_env(Notifier(env), env)
    assert wd.interval == 0.5
    wd.start(0.0)
    # 10 Hz loop on a simulated clock: 3 s on time, then 2 s late, then on time again.
    sent_at = []
    for k in range(1, 52):
        t = k / 10
        on_time = not (3.0 < t <= 5.0)
        if wd.cycle(t, on_time):
            sent_at.append(round(t, 1))
    assert sent_at == [0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 5.1]
    assert _receive(sock) == [b"WATCHDOG=1"] * len(sent_at)
    assert wd.pings == 7 and wd.withheld == 20


def test_watchdog_disabled_without_watchdog_usec(notify_socket: tuple[socket.socket, str]) -> None:
    sock, name = notify_socket
    wd = Watchdog.from_env(Notifier({"NOTIFY_SOCKET": name}), {"NOTIFY_SOCKET": name})
    assert not wd.enabled
    assert not any(wd.cycle(k * 0.1) for k in range(50))
    assert _receive(sock) == []


def test_watchdog_rejects_a_non_positive_interval() -> None:
    with pytest.raises(ValueError, match="interval"):
        Watchdog(Notifier({}), 0.0)
