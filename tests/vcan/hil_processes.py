"""The hardware-in-the-loop bench's processes: firmware-sim, robotd, python-can's logger, the bus
noise generator, each a real process of its own on the vcan interface.

Every process is started with `sys.executable` from the repository root, its stdout and stderr
read line by line by threads (so a chatty process never blocks on a full pipe), and waited for
by what it prints ("ready" lines, JSON documents), never by sleeping. Timeouts here are upper
bounds for a slow VM (Python is ~30x slower inside it), not speed requirements.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

REPO = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent
FIELD = HERE / "hil_field.toml"
CONFIG_TEMPLATE = HERE / "robotd-vcan.toml.in"

PLANNING_LIGHT = HERE / "planning-light.toml"

START_TIMEOUT = 240.0  # [s] for a process to import everything and come up inside the VM
STOP_TIMEOUT = 60.0  # [s] for a process to exit after SIGTERM/SIGINT inside the VM


def free_port() -> int:
    """A TCP port on 127.0.0.1 that is free right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def cpu_seconds(pid: int) -> float | None:
    """User + system CPU time [s] a process has used so far (/proc/PID/stat), None when it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime, stime


def child_pids(pid: int) -> list[int]:
    """The direct children of a process (from /proc), e.g. robotd's planner worker."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            parent = int(stat.read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        if parent == pid:
            found.append(int(stat.parent.name))
    return found


_POLICY_NAMES = {0: "other", 1: "fifo", 2: "rr", 3: "batch", 5: "idle", 6: "deadline"}


def thread_table(pid: int) -> list[dict[str, Any]]:
    """Every thread of a process (/proc/PID/task): name, scheduling policy, real-time priority,
    nice value and the CPU time [s] it used; [] when the process is gone. Where a process's CPU
    went, and whether the scheduling the bench asked for took effect."""
    rows = []
    tick = os.sysconf("SC_CLK_TCK")
    for task in sorted(Path(f"/proc/{pid}/task").glob("[0-9]*"), key=lambda t: int(t.name)):
        try:
            name = (task / "comm").read_text().strip()
            fields = (task / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        rows.append({"tid": int(task.name), "name": name, "policy": _POLICY_NAMES.get(int(fields[38]), fields[38]),
                     "rt_priority": int(fields[37]), "nice": int(fields[16]),
                     "cpu_s": round((int(fields[11]) + int(fields[12])) / tick, 2)})
    return rows


def sched_choice() -> str:
    """$HIL_SCHED: how the bench orders its processes on the CPUs.

    "rt" (the default where it is allowed: root, `chrt` present): firmware-sim SCHED_FIFO
    `FirmwareSim.RT_PRIORITY` (every thread: the twin is hardware of its own), robotd's control
    loop SCHED_FIFO `Robotd.RT_PRIORITY` with reset-on-fork (its other threads - zenoh, the planner
    pool's manager - and its planner worker process stay normal), the test harness normal: on the
    robot, systemd/robotd.service gives the loop the same (CPUSchedulingPolicy=fifo,
    CPUSchedulingResetOnFork=yes). "nice": nice values only (firmware-sim -10, robotd -5), as
    before; what a non-root native run gets."""
    default = "rt" if os.geteuid() == 0 and shutil.which("chrt") else "nice"
    choice = os.environ.get("HIL_SCHED", "") or default
    if choice not in ("rt", "nice"):
        raise ValueError(f"HIL_SCHED must be rt or nice, not {choice!r}")
    return choice


def _toml_string_safe(value: str, what: str) -> str:
    if any(c in value for c in '"\\\n'):
        raise ValueError(f"{what} {value!r} cannot go into a TOML basic string unescaped")
    return value


@dataclass(frozen=True)
class SpeedLimits:
    """The robot's speed limits on the bench [m/s, rad/s] and the planner's safety margin [m]
    (robotd's [planning.robot] v_max, omega_max, safety_margin)."""

    v_max: float
    omega_max: float
    safety_margin: float

    def planning_toml(self) -> str:
        """A [planning.robot] section with these limits."""
        return (
            "[planning.robot]              # derived from the control period (tests/vcan/hil_calibration.py)\n"
            f"v_max = {self.v_max:.4f}\nomega_max = {self.omega_max:.4f}\nsafety_margin = {self.safety_margin:.4f}\n"
        )


def command_stall(axis_watchdog: float, heartbeat_period: float) -> float:
    """How long the command-stall scenario freezes robotd [s]: past the axis watchdog and the
    twin's next two heartbeats, plus a second."""
    return axis_watchdog + 2.0 * heartbeat_period + 1.0


@dataclass(frozen=True)
class BenchRates:
    """The bench's clocks [s, Hz]: robotd's control rate and the twin's ODrive settings (heartbeat
    and encoder-estimate intervals, axis watchdog), which a robot integrator sets to what the robot
    computer keeps up with, and the speed limits that go with the control rate (None: the shipped
    ones). robotd's heartbeat timeout and encoder max age are three heartbeat periods.
    `source`: "native" (the fixed 10 Hz ODrive defaults) or "calibrated" (hil_calibration)."""

    control_rate_hz: float
    heartbeat_period: float
    encoder_period: float
    axis_watchdog: float
    max_lateness: float  # control.max_lateness [periods]: later cycles are skipped
    limits: SpeedLimits | None = None
    source: str = "native"
    tick_period: float = 0.01  # the twin's clock (firmware-sim --tick-period; its default)
    sensor_max_age: float = 0.5  # safety.ultrasonic.max_age (the shipped 0.5 s)
    ultrasonic_rate_hz: float = 10.0  # the twin's sonar frames per second (firmware-sim --ultrasonic-rate; the A02YYUW's)

    @property
    def control_period(self) -> float:
        return 1.0 / self.control_rate_hz

    @property
    def heartbeat_timeout(self) -> float:
        return 3.0 * self.heartbeat_period

    @property
    def state_timeout(self) -> float:
        """motors.state_timeout [s]: the twin reports a new axis state in its next heartbeat and robotd
        reads it in its next cycle: max(5 s, 2 heartbeats + 2 periods) (a fixed 5 s failed the
        command stall's arming at a 2.9 s period, r10 in docs/hil.md)."""
        return max(5.0, 2.0 * self.heartbeat_period + 2.0 * self.control_period)

    @property
    def zenoh_lease(self) -> float:
        """zenoh.lease [s]: twice the command stall's freeze, at least zenoh's 10 s (a freeze beyond
        the lease closed the test's link to robotd and lost the fault event robotd published at the
        thaw: r16 in docs/hil.md, period 1.45 s)."""
        return max(10.0, 2.0 * command_stall(self.axis_watchdog, self.heartbeat_period))

    def firmware_sim_args(self) -> list[str]:
        return ["--heartbeat-period", f"{self.heartbeat_period:g}", "--encoder-period", f"{self.encoder_period:g}",
                "--axis-watchdog", f"{self.axis_watchdog:g}", "--tick-period", f"{self.tick_period:g}",
                "--ultrasonic-rate", f"{self.ultrasonic_rate_hz:g}"]

    def as_dict(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        out["control_period"] = round(self.control_period, 6)
        out["heartbeat_timeout"] = round(self.heartbeat_timeout, 6)
        out["zenoh_lease"] = round(self.zenoh_lease, 6)
        return out


#: natively (a kernel with vcan): the ODrive defaults and the shipped 10 Hz, with the shipped
#: speed limits. Inside the VM the rates come from a calibration instead (hil_calibration.py).
NATIVE_RATES = BenchRates(control_rate_hz=10.0, heartbeat_period=0.1, encoder_period=0.01, axis_watchdog=0.5,
                          max_lateness=0.5)


def rates_choice() -> str:
    """$HIL_RATES: "calibrated" (measure this computer, hil_calibration) or "native" (NATIVE_RATES);
    default: calibrated inside the VM ($VCAN_WHERE=vm), native otherwise."""
    default = "calibrated" if os.environ.get("VCAN_WHERE") == "vm" else "native"
    choice = os.environ.get("HIL_RATES", "") or default
    if choice not in ("calibrated", "native"):
        raise ValueError(f"HIL_RATES must be calibrated or native, not {choice!r}")
    return choice


def render_robotd_config(
    path: Path,
    *,
    channel: str,
    link_dir: Path,
    zenoh_listen: str,
    zenoh_credentials: Path,
    rates: BenchRates,
    extra: str = "",
) -> Path:
    """Write robotd-vcan.toml.in with its @TOKENS@ filled in to `path`, plus `extra` TOML (new
    sections only, e.g. a [goal]) and the rates' speed limits ([planning.robot]); returns `path`."""
    text = CONFIG_TEMPLATE.read_text(encoding="utf-8")
    for token, value in {
        "@CHANNEL@": channel,
        "@LINK_DIR@": str(link_dir),
        "@ZENOH_LISTEN@": zenoh_listen,
        "@ZENOH_CREDENTIALS@": str(zenoh_credentials),
        "@RATE_HZ@": f"{rates.control_rate_hz:g}",
        "@HEARTBEAT_TIMEOUT@": f"{rates.heartbeat_timeout:g}",
        "@STATE_TIMEOUT@": f"{rates.state_timeout:g}",
        "@MAX_LATENESS@": f"{rates.max_lateness:g}",
        "@SENSOR_MAX_AGE@": f"{rates.sensor_max_age:g}",
        "@ZENOH_LEASE@": f"{rates.zenoh_lease:g}",
    }.items():
        text = text.replace(token, _toml_string_safe(value, token))
    leftover = [tok for line in text.splitlines() for tok in re.findall(r"@[A-Z_]+@", line.split("#", 1)[0])]
    if leftover:
        raise ValueError(f"unfilled tokens in {CONFIG_TEMPLATE.name}: {sorted(set(leftover))}")
    if rates.limits is not None:
        extra = (extra + "\n" if extra else "") + rates.limits.planning_toml()
    path.write_text(text + ("\n" + extra if extra else ""), encoding="utf-8")
    return path


OPERATOR = "operator"  # the one user of the bench's zenoh login (robotd-vcan.toml.in's [zenoh.acl] operators)


@dataclass(frozen=True)
class Login:
    """The bench's zenoh login: robotd's dictionary file (`path`, "user:password" lines) and the
    operator's credentials the test session presents."""

    path: Path
    user: str
    password: str


def write_credentials(path: Path) -> Login:
    """A fresh credentials file for robotd's [zenoh.auth] dictionary_file: one operator with a
    random password (0600, as robotd's own files)."""
    password = secrets.token_hex(16)
    path.write_text(f"{OPERATOR}:{password}\n", encoding="utf-8")
    path.chmod(0o600)
    return Login(path, OPERATOR, password)


def planning_choice() -> str:
    """$HIL_PLANNING: "default" (the shipped [planning]) or "light" (planning-light.toml)."""
    choice = os.environ.get("HIL_PLANNING", "default") or "default"
    if choice not in ("default", "light"):
        raise ValueError(f"HIL_PLANNING must be default or light, not {choice!r}")
    return choice


def planning_toml() -> str:
    """The [planning] sections to append to robotd's config for `planning_choice()` ("" for default)."""
    return PLANNING_LIGHT.read_text(encoding="utf-8") if planning_choice() == "light" else ""


def scenario_at(path: Path, x: float, y: float, yaw: float) -> Path:
    """hil_field.toml with its start moved to (x [m], y [m], yaw [rad]): the field a restarted
    firmware-sim must simulate so that the robot is where it stood when its controller died."""
    lines = FIELD.read_text(encoding="utf-8").splitlines()
    moved = [f"start = {{ x = {x:.4f}, y = {y:.4f}, yaw = {yaw:.5f} }}" if ln.startswith("start =") else ln for ln in lines]
    if moved == lines:
        raise ValueError(f"no 'start =' line in {FIELD}")
    path.write_text("\n".join(moved) + "\n", encoding="utf-8")
    return path


@dataclass
class _Line:
    t: float  # time.monotonic() when read [s]
    text: str


class LineLog:
    """Lines of one text stream, read by a thread; wait for a line by predicate."""

    def __init__(self, stream: IO[str], name: str) -> None:
        self.name = name
        self.lines: list[_Line] = []
        self.closed = threading.Event()
        self._cond = threading.Condition()
        self._thread = threading.Thread(target=self._read, args=(stream,), name=f"lines-{name}", daemon=True)
        self._thread.start()

    def _read(self, stream: IO[str]) -> None:
        try:
            for raw in stream:
                with self._cond:
                    self.lines.append(_Line(time.monotonic(), raw.rstrip("\n")))
                    self._cond.notify_all()
        except (OSError, ValueError):
            pass
        finally:
            with self._cond:
                self.closed.set()
                self._cond.notify_all()

    def texts(self, start: int = 0) -> list[str]:
        with self._cond:
            return [ln.text for ln in self.lines[start:]]

    def __len__(self) -> int:
        with self._cond:
            return len(self.lines)

    def wait_for(self, accept: Callable[[str], bool], timeout: float, start: int = 0) -> str | None:
        """The first line from index `start` on that `accept`s, waiting up to `timeout` [s];
        None when the stream ended or the time ran out first."""
        deadline = time.monotonic() + timeout
        index = start
        with self._cond:
            while True:
                while index < len(self.lines):
                    text = self.lines[index].text
                    index += 1
                    if accept(text):
                        return text
                left = deadline - time.monotonic()
                if self.closed.is_set() or left <= 0:
                    return None
                self._cond.wait(left)

    def join(self, timeout: float) -> None:
        self._thread.join(timeout)


@dataclass
class BenchProcess:
    """A child process with its stdout and stderr read into `LineLog`s."""

    name: str
    argv: list[str]
    process: subprocess.Popen[str] = field(init=False)
    stdout: LineLog = field(init=False)
    stderr: LineLog = field(init=False)
    stdin_pipe: bool = False
    niceness: int = 0  # nice(1) increment; negative needs root (else nice warns and runs it as is)
    env: dict[str, str] = field(default_factory=dict)  # added to this process's environment
    #: SCHED_FIFO priority (chrt(1); 0: none), and whether the process's threads and children it
    #: creates start normal again (SCHED_RESET_ON_FORK: only the main thread is real-time)
    rt_priority: int = 0
    rt_reset_on_fork: bool = False

    def __post_init__(self) -> None:
        env = dict(os.environ, PYTHONUNBUFFERED="1", **self.env)
        argv = ["nice", "-n", str(self.niceness), *self.argv] if self.niceness else self.argv
        if self.rt_priority:
            argv = ["chrt", *(["--reset-on-fork"] if self.rt_reset_on_fork else []), "--fifo", str(self.rt_priority), *argv]
        self.process = subprocess.Popen(
            argv,
            cwd=REPO,
            env=env,
            stdin=subprocess.PIPE if self.stdin_pipe else subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        assert self.process.stdout is not None and self.process.stderr is not None
        self.stdout = LineLog(self.process.stdout, f"{self.name}.stdout")
        self.stderr = LineLog(self.process.stderr, f"{self.name}.stderr")

    @property
    def pid(self) -> int:
        return self.process.pid

    @property
    def running(self) -> bool:
        return self.process.poll() is None

    def send_signal(self, sig: signal.Signals) -> None:
        self.process.send_signal(sig)

    def wait(self, timeout: float = STOP_TIMEOUT) -> int:
        """Exit status after the process ends (it is killed if it does not end within `timeout`)."""
        try:
            code = self.process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
            raise AssertionError(f"{self.name} did not exit within {timeout} s; killed\n{self.log_tail()}") from None
        self.stdout.join(5.0)
        self.stderr.join(5.0)
        return code

    def stop(self, sig: signal.Signals = signal.SIGTERM, timeout: float = STOP_TIMEOUT) -> int:
        """Send `sig` (a stopped process is continued first) and return the exit status."""
        if self.running:
            self.process.send_signal(signal.SIGCONT)
            self.process.send_signal(sig)
        return self.wait(timeout)

    def kill(self) -> None:
        """SIGKILL, reaped (no-op when it already ended)."""
        if self.running:
            self.process.kill()
        self.process.wait()
        self.stdout.join(5.0)
        self.stderr.join(5.0)

    def log_tail(self, lines: int = 40) -> str:
        err = self.stderr.texts()[-lines:]
        out = self.stdout.texts()[-lines:]
        return f"--- {self.name} stderr (last {len(err)} lines)\n" + "\n".join(err) + (
            f"\n--- {self.name} stdout\n" + "\n".join(out) if out else ""
        )

    def save_logs(self, directory: Path, prefix: str) -> Path:
        """Write everything it printed to directory/prefix-<name>.log (for a look after the run)."""
        path = directory / f"{prefix}-{self.name}.log"
        path.write_text(
            f"# {' '.join(self.argv)}\n# exit status {self.process.poll()}\n--- stderr\n"
            + "\n".join(self.stderr.texts()) + "\n--- stdout\n" + "\n".join(self.stdout.texts()) + "\n",
            encoding="utf-8",
        )
        return path

    def wait_for_stdout(self, accept: Callable[[str], bool], what: str, timeout: float = START_TIMEOUT) -> str:
        line = self.stdout.wait_for(accept, timeout)
        if line is None:
            state = f"exited with status {self.process.poll()}" if not self.running else f"no such line within {timeout} s"
            raise AssertionError(f"{self.name}: {what}: {state}\n{self.log_tail()}")
        return line


def _json_with(schema: str) -> Callable[[str], bool]:
    def accept(line: str) -> bool:
        if not line.startswith("{"):
            return False
        try:
            return json.loads(line).get("schema") == schema
        except json.JSONDecodeError:
            return False

    return accept


class FirmwareSim(BenchProcess):
    """`firmware-sim` (python -m firmware_sim.cli) on the vcan interface, no camera; its ptys
    published as links in `link_dir` (stable paths for robotd's config, also across restarts).

    It runs at nice -10 (where allowed) and, with HIL_SCHED=rt (`sched_choice`), SCHED_FIFO above
    robotd: on the robot the motor controllers and sensors are hardware of their own whose timing
    does not depend on the robot computer's load; on one slow machine the twin must not be the
    part that misses its ticks and heartbeats.
    """

    NICENESS = -10
    RT_PRIORITY = 20  # HIL_SCHED=rt: SCHED_FIFO, every thread (its tick, its sensor emission), above robotd

    def __init__(self, *, config: Path, scenario: Path, channel: str, link_dir: Path, rates: BenchRates,
                 extra: Sequence[str] = ()) -> None:
        rt = sched_choice() == "rt"
        super().__init__(
            "firmware-sim",
            [
                sys.executable, "-m", "firmware_sim.cli",
                "--scenario", str(scenario), "--config", str(config),
                "--can-interface", "socketcan", "--can-channel", channel,
                "--no-camera", "--link-dir", str(link_dir), *rates.firmware_sim_args(), *extra,
            ],
            niceness=self.NICENESS,
            rt_priority=self.RT_PRIORITY if rt else 0,
        )
        self.ports: dict[str, Any] = {}

    def wait_ready(self, timeout: float = START_TIMEOUT) -> dict[str, Any]:
        """The ports document (firmware-sim/ports/1): it is on the bus and its ptys are open."""
        self.ports = json.loads(self.wait_for_stdout(_json_with("firmware-sim/ports/1"), "ports line", timeout))
        return self.ports

    def finish(self) -> dict[str, Any]:
        """SIGTERM; the summary document (firmware-sim/summary/1: ground truth of the run)."""
        code = self.stop(signal.SIGTERM)
        assert code == 0, f"firmware-sim exited with status {code}\n{self.log_tail()}"
        line = self.stdout.wait_for(_json_with("firmware-sim/summary/1"), 1.0)
        assert line is not None, f"firmware-sim printed no summary\n{self.log_tail()}"
        return json.loads(line)

    def axis_log(self, start: int = 0) -> list[str]:
        """Its 'axis node N: state S, errors E' log lines (the twin's own account of its axes)."""
        return [t for t in self.stderr.texts(start) if "axis node" in t]

    def collisions(self) -> list[str]:
        return [t for t in self.stderr.texts() if "collision at" in t]


class Robotd(BenchProcess):
    """`python -m robotd --config FILE [ARGS...]`: the daemon with its real drivers; `state_dir`
    (created) is its $STATE_DIRECTORY, where robotd keeps its persisted safety state (the e-stop
    latch, the run marker), as systemd's StateDirectory= gives it on the robot.

    It runs at nice -5 (where allowed): above the test harness (the test process, python-can's
    logger, the noise generator, which on a real bench run on another computer), below the twin
    (the motor controllers and sensors are hardware of their own on the robot). With
    HIL_SCHED=rt (`sched_choice`) its main thread - the asyncio control loop - is SCHED_FIFO
    below the twin, with reset-on-fork: its other threads and its planner worker process start
    normal (the worker then 5 steps nicer, robotd.planning.plan_runner), as
    systemd/robotd.service runs it on the robot.
    """

    NICENESS = -5
    RT_PRIORITY = 10  # HIL_SCHED=rt: the control loop's thread SCHED_FIFO, below the twin

    def __init__(self, *, config: Path, args: Sequence[str] = (), state_dir: Path | None = None) -> None:
        env = {}
        if state_dir is not None:
            state_dir.mkdir(parents=True, exist_ok=True)
            env["STATE_DIRECTORY"] = str(state_dir)
        rt = sched_choice() == "rt"
        super().__init__("robotd", [sys.executable, "-m", "robotd", "--config", str(config), *args], env=env,
                         niceness=self.NICENESS, rt_priority=self.RT_PRIORITY if rt else 0, rt_reset_on_fork=True)

    def freeze(self) -> None:
        """SIGSTOP: the whole process stands still, as if its computer hung."""
        self.send_signal(signal.SIGSTOP)

    def thaw(self) -> None:
        self.send_signal(signal.SIGCONT)


class CanLogger(BenchProcess):
    """python-can's logger, `python -m can.logger -i socketcan -c CHANNEL -f FILE.log`: every frame
    on the bus to a candump-format file (.log: python-can's canutils writer), with kernel time
    stamps. Stopped with SIGINT, on which it closes the file."""

    def __init__(self, *, channel: str, path: Path) -> None:
        self.path = path
        super().__init__("can.logger", [sys.executable, "-m", "can.logger", "-i", "socketcan", "-c", channel, "-f", str(path)])

    def wait_ready(self, timeout: float = START_TIMEOUT) -> None:
        self.wait_for_stdout(lambda t: t.startswith("Can Logger (Started"), "start line", timeout)

    def finish(self) -> Path:
        code = self.stop(signal.SIGINT)
        assert code == 0, f"can.logger exited with status {code}\n{self.log_tail()}"
        return self.path


class BusNoise(BenchProcess):
    """tests/vcan/bus_noise.py: frames for other node ids and malformed frames for ours, until
    its stdin closes; then it prints what it sent as one JSON line."""

    def __init__(self, *, channel: str, other_rate: float, malformed_rate: float, our_nodes: Sequence[int]) -> None:
        super().__init__(
            "bus-noise",
            [
                sys.executable, "-m", "tests.vcan.bus_noise", channel,
                "--other-rate", str(other_rate), "--malformed-rate", str(malformed_rate),
                "--our-nodes", ",".join(str(n) for n in our_nodes),
            ],
            stdin_pipe=True,
        )

    def wait_ready(self, timeout: float = START_TIMEOUT) -> None:
        self.wait_for_stdout(lambda t: t == "ready", "ready line", timeout)

    def finish(self) -> dict[str, Any]:
        assert self.process.stdin is not None
        self.process.stdin.close()
        code = self.wait()
        assert code == 0, f"bus-noise exited with status {code}\n{self.log_tail()}"
        line = self.stdout.wait_for(lambda t: t.startswith("{"), 1.0)
        assert line is not None, f"bus-noise printed no counts\n{self.log_tail()}"
        return json.loads(line)
