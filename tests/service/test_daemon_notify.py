"""The systemd notify protocol of the running daemon against a test NOTIFY_SOCKET: READY=1 only
once the HAL is configured, WATCHDOG=1 at half of WATCHDOG_USEC while the loop meets its
deadlines, none while the loop stalls, STATUS= lines, STOPPING=1 at the end."""

from __future__ import annotations

import socket
import threading
import time

import pytest

from tests.service.conftest import free_port
from tests.service.daemon_support import CORRIDOR, RunningDaemon, scenario_file, sim_config, wait_for

pytestmark = pytest.mark.timeout(120)

WATCHDOG_USEC = 400_000  # pings every 0.2 s


class NotifySocket:
    """A datagram socket standing in for systemd; records (receive time, lines, daemon snapshot)."""

    def __init__(self, path: str, snapshot) -> None:
        self.path = path
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(path)
        self.sock.settimeout(0.2)
        self.snapshot = snapshot
        self.received: list[tuple[float, list[str], object]] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.sock.recv(4096)
            except TimeoutError:
                continue
            except OSError:
                return
            entry = (time.monotonic(), data.decode().split("\n"), self.snapshot())
            with self._lock:
                self.received.append(entry)

    def lines(self, key: str) -> list[tuple[float, list[str], object]]:
        with self._lock:
            return [r for r in self.received if any(line.startswith(key) for line in r[1])]

    def close(self) -> None:
        self._stop.set()
        self._thread.join(1.0)
        self.sock.close()


def test_notify_protocol_ready_watchdog_stall_stopping(tmp_path) -> None:
    port = free_port()
    cfg = sim_config(scenario_file(tmp_path, CORRIDOR), port, sim={"use_scenario_goal": False})
    path = str(tmp_path / "notify.sock")
    env = {"NOTIFY_SOCKET": path, "WATCHDOG_USEC": str(WATCHDOG_USEC)}
    holder: dict[str, RunningDaemon] = {}

    def snapshot() -> object:  # what the daemon had done when a datagram arrived
        d = holder["rd"].daemon if "rd" in holder else None
        if d is None or d.motors is None:
            return ("no motors", None)
        return (d.motors.driver.lifecycle, d.ultrasonic is not None)

    systemd = NotifySocket(path, snapshot)
    try:
        rd = RunningDaemon(cfg, env=env)
        holder["rd"] = rd
        with rd:
            daemon = rd.daemon
            assert daemon is not None and daemon.watchdog.interval == pytest.approx(WATCHDOG_USEC / 2e6)
            assert wait_for(lambda: len(systemd.lines("WATCHDOG=1")) >= 3, 20)
            ready = systemd.lines("READY=1")
            assert len(ready) == 1
            assert ready[0][2] == ("inactive", True), "READY before the HAL was configured"
            first_ping = systemd.lines("WATCHDOG=1")[0][0]
            assert ready[0][0] <= first_ping
            assert any("STATUS=idle" in line for r in systemd.lines("STATUS=") for line in r[1])

            # pings at the interval: never more than one per 0.2 s (+ slack for delivery jitter)
            t0, n0 = time.monotonic(), len(systemd.lines("WATCHDOG=1"))
            assert wait_for(lambda: time.monotonic() - t0 >= 1.5, 5)
            t1, n1 = time.monotonic(), len(systemd.lines("WATCHDOG=1"))
            assert 1 <= n1 - n0 <= (t1 - t0) / 0.2 + 2

            # a stalled loop: every cycle overruns its deadline -> no pings at all
            stalls = []

            def stall(_: object) -> None:
                stalls.append(time.monotonic())
                time.sleep(0.25)

            withheld = daemon.watchdog.withheld
            rd.call(lambda: setattr(daemon, "cycle_hook", stall))
            assert wait_for(lambda: len(stalls) >= 2, 10)
            during = len(systemd.lines("WATCHDOG=1"))
            assert wait_for(lambda: len(stalls) >= 8, 15)
            assert len(systemd.lines("WATCHDOG=1")) == during, "pinged while the loop was stalling"
            assert daemon.watchdog.withheld >= withheld + 6
            assert daemon.stats.deadline_misses >= 6

            # the loop recovers: pings again
            rd.call(lambda: setattr(daemon, "cycle_hook", None))
            assert wait_for(lambda: len(systemd.lines("WATCHDOG=1")) > during, 10)
        assert wait_for(lambda: bool(systemd.lines("STOPPING=1")), 5)
        assert rd.error is None
    finally:
        systemd.close()


def test_failing_cycles_feed_no_watchdog_and_end_robotd_with_status_7(tmp_path) -> None:
    from robotd.service.daemon import EXIT_CYCLE_FAILURES

    port = free_port()
    cfg = sim_config(scenario_file(tmp_path, CORRIDOR), port, control={"max_failed_cycles": 6})
    path = str(tmp_path / "notify.sock")
    env = {"NOTIFY_SOCKET": path, "WATCHDOG_USEC": str(WATCHDOG_USEC)}
    systemd = NotifySocket(path, lambda: None)
    failures: list[float] = []
    try:
        rd = RunningDaemon(cfg, env=env)
        with rd:
            daemon = rd.daemon
            assert daemon is not None
            assert wait_for(lambda: len(systemd.lines("WATCHDOG=1")) >= 2, 20)
            assert wait_for(lambda: daemon.last_command is not None and max(abs(daemon.last_command)) > 0.1, 30)

            def fail(_: object) -> None:
                failures.append(time.monotonic())
                raise RuntimeError("injected cycle failure")

            rd.call(lambda: setattr(daemon, "cycle_hook", fail))
            assert rd.finished.wait(30), "robotd kept running on failing cycles"
            assert daemon.exit_code == EXIT_CYCLE_FAILURES
            assert len(failures) == 6 and daemon.counters["cycle_errors"] == 6
            first_failure = failures[0]
            late_pings = [t for t, _, _ in systemd.lines("WATCHDOG=1") if t > first_failure + 0.05]
            assert not late_pings, "WATCHDOG=1 sent after cycles started failing"
            assert daemon.watchdog.withheld >= 6
            assert list(daemon.last_command) == [0.0, 0.0]
            assert daemon.motors is not None and daemon.motors.driver.lifecycle != "active"  # disarmed at exit
        assert rd.error is None
        assert daemon.safety_state.previous_unclean is False
        assert (daemon.safety_state.directory / "run.json").exists(), "an exit on failures must count as unclean"
    finally:
        systemd.close()
