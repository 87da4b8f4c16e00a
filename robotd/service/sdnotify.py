"""The systemd notify protocol (sd_notify) without libsystemd.

A message is one datagram of newline-separated ``KEY=VALUE`` lines sent to the AF_UNIX socket
named by ``$NOTIFY_SOCKET``: a filesystem path, or a name starting with '@' for the abstract
namespace. ``Notifier`` is a no-op when ``$NOTIFY_SOCKET`` is unset (the daemon run by hand or in
tests), and never raises: a failed send is logged once and counted.

``Watchdog`` paces ``WATCHDOG=1``: systemd sets ``$WATCHDOG_USEC`` (from ``WatchdogSec=``) and
``$WATCHDOG_PID``; the pings go out at half that interval, and only when ``$WATCHDOG_PID`` is unset
or names this process. The control loop calls ``Watchdog.cycle(now, on_time)`` once per cycle, with
``on_time`` false for a cycle that missed its deadline: a stalled or overrunning loop stops the pings
and systemd restarts the service.
"""

from __future__ import annotations

import logging
import os
import socket
from collections.abc import Mapping

log = logging.getLogger(__name__)


def _socket_address(name: str) -> str | bytes:
    """The AF_UNIX address for a ``$NOTIFY_SOCKET`` value ('@' means the abstract namespace)."""
    if name.startswith("@"):
        return b"\0" + name[1:].encode()
    return name


class Notifier:
    """Sends sd_notify datagrams to ``$NOTIFY_SOCKET`` (read from ``env``, default ``os.environ``).

    Every method returns True when a datagram went out, False when disabled or when sending
    failed (``errors`` counts the failures).
    """

    def __init__(self, env: Mapping[str, str] | None = None) -> None:
        env = os.environ if env is None else env
        name = env.get("NOTIFY_SOCKET", "")
        self._address: str | bytes | None = None
        if name.startswith(("/", "@")) and len(name) > 1:
            self._address = _socket_address(name)
        elif name:
            log.warning("NOTIFY_SOCKET=%r is neither a path nor an abstract name; not notifying", name)
        self._sock: socket.socket | None = None
        self.sent = 0
        self.errors = 0

    @property
    def enabled(self) -> bool:
        return self._address is not None

    def notify(self, *lines: str) -> bool:
        """Send ``lines`` (each ``KEY=VALUE``) as one datagram."""
        if self._address is None:
            return False
        message = "\n".join(line.replace("\n", " ") for line in lines).encode()
        try:
            if self._sock is None:
                self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
            self._sock.sendto(message, self._address)
        except OSError as exc:
            self.errors += 1
            if self.errors == 1:
                log.warning("sd_notify to %r failed: %s (further failures are only counted)", self._address, exc)
            return False
        self.sent += 1
        return True

    def ready(self, status: str | None = None) -> bool:
        """READY=1: start-up finished (the HAL is configured)."""
        return self.notify("READY=1", *([f"STATUS={status}"] if status else []))

    def status(self, text: str) -> bool:
        """STATUS=...: one line saying what the service is doing (shown by ``systemctl status``)."""
        return self.notify(f"STATUS={text}")

    def watchdog(self) -> bool:
        """WATCHDOG=1: keep-alive ping."""
        return self.notify("WATCHDOG=1")

    def stopping(self, status: str | None = None) -> bool:
        """STOPPING=1: shutdown has begun."""
        return self.notify("STOPPING=1", *([f"STATUS={status}"] if status else []))

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def __enter__(self) -> Notifier:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def watchdog_interval(env: Mapping[str, str] | None = None, pid: int | None = None) -> float | None:
    """Seconds between WATCHDOG=1 pings: half of ``$WATCHDOG_USEC``.

    None when the watchdog is off for this process: ``$WATCHDOG_USEC`` unset, not a positive
    integer, or ``$WATCHDOG_PID`` set to another process's pid (``pid`` defaults to ours).
    """
    env = os.environ if env is None else env
    usec = env.get("WATCHDOG_USEC", "")
    if not usec.isdigit() or int(usec) == 0:
        return None
    watchdog_pid = env.get("WATCHDOG_PID", "")
    if watchdog_pid and (not watchdog_pid.isdigit() or int(watchdog_pid) != (os.getpid() if pid is None else pid)):
        return None
    return int(usec) / 2e6


class Watchdog:
    """Paces WATCHDOG=1 pings from the control loop.

    interval: seconds between pings (``watchdog_interval()``); None disables the watchdog.
    ``cycle(now, on_time)`` pings when ``on_time`` and at least ``interval`` seconds have passed
    since the last ping (or since ``start``); ``now`` is any monotonic clock in seconds.
    """

    def __init__(self, notifier: Notifier, interval: float | None) -> None:
        if interval is not None and not interval > 0:
            raise ValueError(f"watchdog interval must be > 0 s, got {interval}")
        self.notifier = notifier
        self.interval = interval
        self._last: float | None = None
        self.pings = 0
        self.withheld = 0

    @classmethod
    def from_env(cls, notifier: Notifier, env: Mapping[str, str] | None = None) -> Watchdog:
        return cls(notifier, watchdog_interval(env) if notifier.enabled else None)

    @property
    def enabled(self) -> bool:
        return self.interval is not None

    def start(self, now: float) -> None:
        """Mark ``now`` as the reference time (call when READY=1 goes out)."""
        self._last = now

    def cycle(self, now: float, on_time: bool = True) -> bool:
        """Called once per control cycle; returns True when a ping was sent."""
        if self.interval is None:
            return False
        if not on_time:
            self.withheld += 1
            return False
        if self._last is not None and now - self._last < self.interval:
            return False
        self._last = now
        if self.notifier.watchdog():
            self.pings += 1
            return True
        return False
