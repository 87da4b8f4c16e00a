"""robotd's persisted safety state: the e-stop latch and the run marker, in the state directory.

An e-stop is a safety device: once latched it must survive a crash, a SIGKILL, a systemd
watchdog restart and a reboot, and only ``cmd/resume`` releases it. The latch therefore lives in
a small JSON file (``estop.json``) written atomically (temporary file in the same directory,
fsync, rename, fsync of the directory), before the daemon reports the e-stop as latched.

The run marker (``run.json``) is written when robotd starts and removed when it stops cleanly;
finding it at start-up means the previous run did not end cleanly (crash, SIGKILL, watchdog
restart, exit on failing cycles), and robotd comes up disarmed (see `DaemonConfig.safety`).

Where (`resolve_state_dir`): ``[safety] state_dir`` if set, else ``$STATE_DIRECTORY`` (systemd's
``StateDirectory=robotd``; the first entry when it lists several), else
``$XDG_STATE_HOME/robotd``, else ``~/.local/state/robotd``.

A latch file that cannot be read or parsed counts as latched (fail safe): the reason says so.
A latch that cannot be written is still latched in memory (the robot stops); the failure is
reported, never a reason not to stop. All methods are thread-safe (the command server thread
engages the latch directly, without waiting for the control loop).
"""

from __future__ import annotations

import json
import logging
import os
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path

log = logging.getLogger("robotd.safety_state")

ESTOP_FILE = "estop.json"
RUN_FILE = "run.json"
SCHEMA_VERSION = 1


class EstopSource(StrEnum):
    """Who asked for the e-stop."""

    OPERATOR = "operator"  # cmd/estop over zenoh
    BUS = "bus"  # the axes report ESTOP_REQUESTED (an Estop frame from another node, or their own)
    PERSISTED = "persisted"  # found latched in the state directory at start-up
    INTERNAL = "internal"  # robotd itself (e.g. an unreadable latch file)


@dataclass(frozen=True)
class EstopLatch:
    """The latch as stored: reason (free text, short), source, when [ns since the epoch]."""

    reason: str
    source: EstopSource
    stamp_ns: int


def resolve_state_dir(configured: str | None, env: Mapping[str, str] | None = None) -> Path:
    """The state directory: the config key, else $STATE_DIRECTORY, else the per-user default."""
    environ = os.environ if env is None else env
    if configured:
        return Path(configured).expanduser()
    systemd = environ.get("STATE_DIRECTORY", "").split(":")[0]
    if systemd:
        return Path(systemd)
    xdg = environ.get("XDG_STATE_HOME", "")
    if xdg:
        return Path(xdg) / "robotd"
    return Path(environ.get("HOME") or Path.home()) / ".local" / "state" / "robotd"


def _write_atomic(path: Path, data: bytes) -> None:
    """Replace `path` with `data`: tmp file in the same directory, fsync, rename, fsync the dir."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    try:
        os.write(fd, data)
        os.fsync(fd)
    finally:
        os.close(fd)
    os.replace(tmp, path)
    _fsync_dir(path.parent)


def _fsync_dir(directory: Path) -> None:
    fd = os.open(directory, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class SafetyState:
    """The state directory's e-stop latch and run marker.

    `open()` creates the directory (mode 0700) and reads what the previous run left:
    `latch` (the persisted e-stop or None) and `previous_unclean` (the run marker was there).
    """

    def __init__(self, directory: Path) -> None:
        self.directory = directory
        self._lock = threading.Lock()
        self.latch: EstopLatch | None = None
        self.previous_unclean = False
        self.previous_run: dict[str, object] = {}
        self.write_errors = 0
        self.last_write_error = ""

    # ------------------------------------------------------------------ start-up
    def open(self) -> None:
        """Create the directory and load the latch and the run marker; OSError if unusable."""
        self.directory.mkdir(mode=0o700, parents=True, exist_ok=True)
        if not os.access(self.directory, os.W_OK | os.X_OK):
            raise PermissionError(f"state directory {self.directory} is not writable")
        self.latch = self._read_latch()
        marker = self.directory / RUN_FILE
        if marker.exists():
            self.previous_unclean = True
            try:
                loaded = json.loads(marker.read_bytes())
                self.previous_run = loaded if isinstance(loaded, dict) else {}
            except (OSError, ValueError):
                self.previous_run = {}

    def _read_latch(self) -> EstopLatch | None:
        path = self.directory / ESTOP_FILE
        try:
            raw = path.read_bytes()
        except FileNotFoundError:
            return None
        except OSError as exc:
            return EstopLatch(f"e-stop state file {path} unreadable ({exc.strerror}): treated as latched",
                              EstopSource.INTERNAL, time.time_ns())
        try:
            data = json.loads(raw)
            if not isinstance(data, dict):
                raise ValueError("not a JSON object")
            if data.get("latched") is False:
                return None
            source = EstopSource(str(data.get("source", EstopSource.INTERNAL)))
            stamp = int(data.get("stamp_ns", 0))
            return EstopLatch(str(data.get("reason", ""))[:200], source, stamp)
        except (ValueError, TypeError) as exc:
            return EstopLatch(f"e-stop state file {path} corrupt ({exc}): treated as latched",
                              EstopSource.INTERNAL, time.time_ns())

    def mark_running(self, pid: int | None = None) -> None:
        """Write the run marker (removed by `mark_clean_exit`)."""
        body = {"schema_version": SCHEMA_VERSION, "pid": pid or os.getpid(), "started_ns": time.time_ns()}
        self._write(RUN_FILE, body)

    def mark_clean_exit(self) -> None:
        """Remove the run marker: the next start is a fresh one."""
        with self._lock:
            try:
                (self.directory / RUN_FILE).unlink(missing_ok=True)
                _fsync_dir(self.directory)
            except OSError as exc:
                self._failed(RUN_FILE, exc)

    # ------------------------------------------------------------------ the latch
    @property
    def latched(self) -> bool:
        return self.latch is not None

    def engage(self, reason: str, source: EstopSource) -> bool:
        """Latch (and persist) an e-stop; True if it was not latched before. Never raises."""
        with self._lock:
            if self.latch is not None:
                return False
            latch = self.latch = EstopLatch(reason[:200], source, time.time_ns())
            self._write_locked(ESTOP_FILE, {"schema_version": SCHEMA_VERSION, "latched": True, "reason": latch.reason,
                                            "source": str(latch.source), "stamp_ns": latch.stamp_ns})
        return True

    def release(self) -> EstopLatch | None:
        """Release the latch (cmd/resume only); the released latch, or None if none was set."""
        with self._lock:
            latch, self.latch = self.latch, None
            if latch is not None:
                try:
                    (self.directory / ESTOP_FILE).unlink(missing_ok=True)
                    _fsync_dir(self.directory)
                except OSError as exc:
                    self._failed(ESTOP_FILE, exc)
        return latch

    # ------------------------------------------------------------------ internals
    def _write(self, name: str, body: Mapping[str, object]) -> None:
        with self._lock:
            self._write_locked(name, body)

    def _write_locked(self, name: str, body: Mapping[str, object]) -> None:
        try:
            _write_atomic(self.directory / name, json.dumps(body).encode())
        except OSError as exc:
            self._failed(name, exc)

    def _failed(self, name: str, exc: OSError) -> None:
        self.write_errors += 1
        self.last_write_error = f"{self.directory / name}: {exc.strerror or exc}"
        log.error("safety state: cannot write %s", self.last_write_error)
