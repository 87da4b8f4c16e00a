"""robotd-bench faults: the real daemon on its twin, through every fault, judged from outside.

    robotd-bench faults --json faults.json            # every case (about 5-8 minutes)
    robotd-bench faults --quick --json faults.json    # the CI subset (about 1-2 minutes)
    robotd-bench faults --case estop --case bus_estop

Each case starts `robotd.service.daemon.Daemon` in-process with ``[sim]`` (the firmware twin on a
python-can virtual bus, pty sensors, the MJPEG camera on 127.0.0.1 where the case needs the
camera), zenoh on a free 127.0.0.1 port, and its own temporary state directory; waits until the
robot drives down an empty corridor; injects the fault (through the rig's live fault switches, a
frame from another node on the CAN bus, a zenoh command, or a hook in the control cycle); watches;
clears the fault (or sends ``cmd/resume`` and a goal where only an operator may release it) and
checks that the robot drives again.

Judged from outside the daemon: events from a zenoh subscriber on ``robot/<id>/events``; the wheel
command as it reaches the twin's axes (sampled every 5 ms: an axis not in closed-loop control or
with a zero velocity setpoint counts as stopped); collisions from the twin's truth. One JSON
record per case::

    {fault, detected, stop_ms, event, recovered, collision,       # the issue's fields
     detect_ms, held, depends_on, note}                           # and what explains them

detected: an event of the kinds the case expects arrived after the fault; stop_ms: fault to a zero
(or, for a slow-down policy, capped) wheel command at the twin that then held for 0.5 s [ms], null
when no stop is due or none came; event: the first expected event kind seen; recovered: the robot drove again after the
fault was cleared (after ``cmd/resume`` for e-stops); held: for e-stops, nothing moved before
``cmd/resume`` (null otherwise); depends_on: "sensors" for the rows whose detection the sensors
work (ultrasonic plausibility, camera rejected-frame health) provides.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import logging
import math
import socket
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Any

import zenoh

if TYPE_CHECKING:
    from firmware_sim.rig import SimRig

CORRIDOR = """
name = "bench_corridor"
description = "an empty 40 m x 6 m corridor for the fault bench"
world = { width = 40.0, height = 6.0 }
start = { x = 1.5, y = 3.0, yaw = 0.0 }
goal = { x = 38.0, y = 3.0, tolerance = 0.3 }
time_limit = 300.0
"""

# The corridor with a box ahead, 0.9 m left of the path: inside front_left's cone (and the
# camera's view) from 4 m to about 1.5 m before the robot passes it. In the empty corridor the
# front cones never see anything (the far wall is 36 m ahead) and the side cones are outside the
# camera's view, so a sensor stuck at "nothing in range" there says what the truth says; the box
# gives the stuck sensor something to miss.
BOX_AHEAD = """
[[obstacles]]
shape = "circle"
center = [6.5, 3.9]
radius = 0.3
"""

ESTOP_CMD = 0x02  # ODrive CAN Simple Estop
SAMPLE_PERIOD = 0.005  # s, twin sampling
MOVING = 0.2  # m/s rim speed: the robot drives
ULTRASONIC_CAP = 0.15  # m/s, the bench's [safety] slow caps
CAMERA_CAP = 0.25


class StopKind(StrEnum):
    """What the case expects the wheels to do."""

    NONE = "none"  # no stop is due
    ZERO = "zero"  # brake to zero
    CAP = "cap"  # slow to the stale-sensor cap


@dataclass
class Record:
    """One row of the bench's JSON."""

    fault: str
    detected: bool
    stop_ms: float | None
    event: str | None
    recovered: bool
    collision: bool
    detect_ms: float | None = None
    held: bool | None = None
    depends_on: str | None = None
    note: str = ""


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class DaemonRun:
    """The daemon in a background thread, a zenoh observer, and a 200 Hz sampler of the twin."""

    def __init__(self, sections: dict[str, Any], state_dir: Path, scenario: Path, robot_id: str = "bench") -> None:
        from robotd.service.config import parse_config
        from robotd.service.daemon import Daemon

        self.port = _free_port()
        data: dict[str, Any] = {
            "robot_id": robot_id,
            "sim": {"enabled": True, "scenario": str(scenario), "camera_fps": 5.0},
            "camera": {"enabled": False},
            "zenoh": {"listen": [f"tcp/127.0.0.1:{self.port}"], "commands_enabled": True},
            "control": {"sensor_startup_timeout": 3.0},
            "safety": {
                "state_dir": str(state_dir),
                "ultrasonic": {"max_age": 0.5, "action": "slow", "speed_cap": ULTRASONIC_CAP},
                "camera": {"max_age": 1.0, "action": "slow", "speed_cap": CAMERA_CAP},
            },
        }
        for key, value in sections.items():
            data[key] = {**data[key], **value} if isinstance(data.get(key), dict) else value
        self.config = parse_config(data, "faults bench")
        self.robot_id = robot_id
        self.daemon = Daemon(self.config)
        self.loop: asyncio.AbstractEventLoop | None = None
        self.error: BaseException | None = None
        self.finished = threading.Event()
        self.events: list[tuple[int, str, dict[str, Any]]] = []  # (stamp_ns, kind, data)
        self.modes: list[tuple[int, str]] = []
        self.samples: list[tuple[int, float]] = []  # (time_ns, largest commanded rim speed [m/s] at the twin)
        self._lock = threading.Lock()
        self._stop_sampling = threading.Event()
        self._thread = threading.Thread(target=self._main, name="bench-daemon", daemon=True)
        self._sampler = threading.Thread(target=self._sample, name="bench-sampler", daemon=True)
        self.session: zenoh.Session | None = None

    # ------------------------------------------------------------------ lifecycle
    def _main(self) -> None:
        async def go() -> None:
            self.loop = asyncio.get_running_loop()
            await self.daemon.run()

        try:
            asyncio.run(go())
        except BaseException as exc:
            self.error = exc
        finally:
            self.finished.set()

    def start(self, timeout: float = 60.0) -> DaemonRun:
        from robotd.service.zenoh_config import client_config
        from robotd.service.zenoh_link import open_client

        self._thread.start()
        if not wait(lambda: self.finished.is_set() or self.daemon.ready.is_set(), timeout) or self.finished.is_set():
            raise RuntimeError(f"the daemon did not start: {self.error!r}")
        endpoints = [f"tcp/127.0.0.1:{self.port}"]
        self.session = open_client(client_config(endpoints), endpoints)
        self._subs = [
            self.session.declare_subscriber(f"robot/{self.robot_id}/events", self._on_event),
            self.session.declare_subscriber(f"robot/{self.robot_id}/state", self._on_state),
        ]
        self._sampler.start()
        return self

    def stop(self, timeout: float = 30.0) -> None:
        if self.loop is not None and not self.finished.is_set():
            self.loop.call_soon_threadsafe(self.daemon.request_stop, "bench")
        self.finished.wait(timeout)
        self._stop_sampling.set()
        if self._sampler.is_alive():
            self._sampler.join(2.0)
        if self.session is not None:
            for sub in self._subs:
                sub.undeclare()
            self.session.close()
            self.session = None

    # ------------------------------------------------------------------ observation
    def _on_event(self, sample: zenoh.Sample) -> None:
        try:
            msg = json.loads(sample.payload.to_bytes())
        except ValueError:
            return
        with self._lock:
            self.events.append((int(msg.get("stamp_ns", time.time_ns())), str(msg.get("kind")), msg.get("data") or {}))

    def _on_state(self, sample: zenoh.Sample) -> None:
        try:
            msg = json.loads(sample.payload.to_bytes())
        except ValueError:
            return
        with self._lock:
            self.modes.append((int(msg.get("stamp_ns", 0)), str(msg.get("mode"))))

    def _sample(self) -> None:
        transmission = self.config.motors.transmission
        scale = 2.0 * math.pi * transmission.wheel_radius / transmission.gear_ratio
        while not self._stop_sampling.is_set() and not self.finished.is_set():
            rig = self.daemon.sim.rig if self.daemon.sim is not None else None
            try:
                axes = rig.odrive.snapshot()["axes"].values() if rig is not None else ()
            except Exception:  # the rig stopping under us
                break
            rims = [abs(a["input_vel"]) * scale if a["state"] == "CLOSED_LOOP_CONTROL" else 0.0 for a in axes]
            with self._lock:
                self.samples.append((time.time_ns(), max(rims, default=0.0)))
            time.sleep(SAMPLE_PERIOD)

    def rim(self) -> float:
        with self._lock:
            return self.samples[-1][1] if self.samples else 0.0

    def moving(self) -> bool:
        return self.rim() > MOVING

    def first_event(self, kinds: tuple[str, ...], since_ns: int) -> tuple[int, str] | None:
        with self._lock:
            for stamp, kind, _ in self.events:
                if stamp >= since_ns and kind in kinds:
                    return stamp, kind
        return None

    def first_stop(self, since_ns: int, threshold: float, sustain_ns: int = 500_000_000) -> int | None:
        """The first time after since_ns from which the command stayed at or below threshold for sustain_ns."""
        with self._lock:
            samples = [(t, rim) for t, rim in self.samples if t >= since_ns]
        start: int | None = None
        for t, rim in samples:
            if rim > threshold:
                start = None
            elif start is None:
                start = t
            if start is not None and t - start >= sustain_ns:
                return start
        return None

    def moved_between(self, t0_ns: int, t1_ns: int) -> bool:
        with self._lock:
            return any(t0_ns <= t <= t1_ns and rim > MOVING for t, rim in self.samples)

    def mode(self) -> str | None:
        with self._lock:
            return self.modes[-1][1] if self.modes else None

    def collided(self) -> bool:
        rig = self.daemon.sim.rig if self.daemon.sim is not None else None
        try:
            return bool(rig.truth().collided) if rig is not None else False
        except Exception:
            return False

    # ------------------------------------------------------------------ actions
    def call(self, fn: Callable[[], None]) -> None:
        assert self.loop is not None
        self.loop.call_soon_threadsafe(fn)

    def command(self, name: str, body: bytes = b"{}") -> dict[str, Any] | None:
        assert self.session is not None
        for reply in self.session.get(f"robot/{self.robot_id}/cmd/{name}", payload=body,
                                      encoding=zenoh.Encoding.APPLICATION_JSON, timeout=5.0):
            if reply.ok is not None:
                answer: dict[str, Any] = json.loads(reply.ok.payload.to_bytes())
                return answer
        return None

    def _rig(self) -> SimRig:
        assert self.daemon.sim is not None, "the bench runs the daemon with [sim] enabled"
        return self.daemon.sim.rig

    def fault(self, text: str, on: bool = True) -> None:
        from firmware_sim.rig.faults import parse_fault

        self._rig().apply_fault(parse_fault(text), on)

    def bus_estop(self) -> None:
        import can

        interface, channel = self._rig().can_bus
        with can.Bus(interface=interface, channel=channel) as bus:
            node = self.config.motors.node_id_left
            bus.send(can.Message(arbitration_id=node << 5 | ESTOP_CMD, data=b"", is_extended_id=False))


def wait(condition: Callable[[], bool], timeout: float, poll: float = 0.02) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(poll)
    return condition()


# --------------------------------------------------------------------------- the cases
Action = Callable[[DaemonRun], object]


@dataclass(frozen=True)
class FaultCase:
    """One fault: how to cause it and clear it, and what the daemon must do about it."""

    name: str
    inject: Action
    clear: Action
    expect: tuple[str, ...]
    stop: StopKind = StopKind.ZERO
    cap: float = 0.0
    camera: bool = False
    latched: bool = False  # only cmd/resume may release it
    depends_on: str | None = None
    quick: bool = False
    hold: float = 4.0  # s watched after the fault
    sections: dict[str, Any] = field(default_factory=dict)
    extra_world: str = ""  # TOML appended to the corridor scenario (obstacles)
    note: str = ""


def _fault(text: str) -> tuple[Action, Action]:
    return (lambda r: r.fault(text, True)), (lambda r: r.fault(text, False))


def _nothing(_: DaemonRun) -> None:
    return None


def _resume_and_drive(r: DaemonRun) -> None:
    r.command("resume")
    r.command("goal", json.dumps({"x": 38.0, "y": 3.0}).encode())


def _failing_cycles(count: int | None) -> Action:
    def inject(r: DaemonRun) -> None:
        left = [count if count is not None else -1]

        def hook(_: object) -> None:
            if left[0] == 0:
                return
            left[0] -= 1
            raise RuntimeError("bench: injected cycle failure")

        r.call(lambda: setattr(r.daemon, "cycle_hook", hook))

    return inject


def _stall(seconds: float) -> Action:
    def inject(r: DaemonRun) -> None:
        done = [False]

        def hook(_: object) -> None:
            if not done[0]:
                done[0] = True
                time.sleep(seconds)

        r.call(lambda: setattr(r.daemon, "cycle_hook", hook))

    return inject


STALE = ("sensor_stale", "sensor_degraded", "sensor_implausible", "fault")


def cases() -> list[FaultCase]:
    """Every case of the bench, in the issue's order."""
    loss30, loss30_off = _fault("can_loss=0.3")
    loss100, loss100_off = _fault("can_loss=1.0")
    silent, silent_off = _fault("can_silent:left")
    garbage, garbage_off = _fault("serial_garbage:all=0.5")
    checksum, checksum_off = _fault("serial_bad_checksum:all=0.5")
    far, far_off = _fault("serial_stick:all=5000")
    near, near_off = _fault("serial_stick:front_left=600")
    frozen, frozen_off = _fault("camera=frozen")
    lost, lost_off = _fault("camera=lost")
    resized, resized_off = _fault("camera=resized")
    return [
        FaultCase("can_loss_30", loss30, loss30_off, ("fault", "motors_degraded"), StopKind.NONE,
                  note="30 % of CAN frames lost both ways: heartbeats still arrive in time; no stop is due"),
        FaultCase("can_loss_100", loss100, loss100_off, ("fault",), quick=True),
        FaultCase("silent_node", silent, silent_off, ("fault",)),
        FaultCase("motor_error", lambda r: r.fault("motor_error:right"), _nothing, ("fault",)),
        FaultCase("bus_estop", lambda r: r.bus_estop(), _resume_and_drive, ("estop",), latched=True, quick=True,
                  note="an Estop frame from another node on the CAN bus (e.g. a safety controller)"),
        FaultCase("serial_garbage", garbage, garbage_off, STALE, StopKind.CAP, ULTRASONIC_CAP, depends_on="sensors",
                  note="garbage bursts before half the frames of every ultrasonic sensor"),
        FaultCase("bad_checksums", checksum, checksum_off, STALE, StopKind.CAP, ULTRASONIC_CAP, depends_on="sensors",
                  note="a wrong SUM byte in half the frames of every ultrasonic sensor"),
        FaultCase("ultrasonic_stuck_far", far, far_off, STALE, StopKind.CAP, ULTRASONIC_CAP, camera=True,
                  depends_on="sensors", extra_world=BOX_AHEAD,
                  note="every sensor repeats 5000 mm ('nothing in range') while the robot drives towards a box"
                  " in front_left's cone"),
        FaultCase("ultrasonic_stuck_near", near, near_off, STALE, StopKind.CAP, ULTRASONIC_CAP, depends_on="sensors",
                  note="front_left repeats 600 mm while the robot drives (an obstacle that never comes closer)"),
        FaultCase("camera_frozen", frozen, frozen_off, STALE, StopKind.CAP, CAMERA_CAP, camera=True,
                  note="the stream repeats one picture: judged stale by age (the HAL sees no new frame)"),
        FaultCase("camera_lost", lost, lost_off, STALE, StopKind.CAP, CAMERA_CAP, camera=True, quick=True),
        FaultCase("camera_rejected", resized, resized_off, STALE, StopKind.CAP, CAMERA_CAP, camera=True,
                  depends_on="sensors", note="frames at half the camera model's size, which perception rejects"),
        # 8 failed cycles, 0.8 s of zero commands: a stop counts once the command stays zero for
        # 0.5 s (first_stop), and 5 cycles were exactly that long, so it depended on the first
        # command after them (accelerating again: no stop, a CI failure under load)
        FaultCase("cycle_exceptions", _failing_cycles(8), _nothing, ("cycle_error",), quick=True,
                  note="8 control cycles raise (below control.max_failed_cycles = 10): zero wheels, the loop goes on"),
        FaultCase("cycle_exceptions_persistent", _failing_cycles(None), _nothing, ("cycle_failures",),
                  note="every cycle raises: exit 7 after 10; 'recovered' = the restarted robotd (disarmed) drives"
                  " again on cmd/goal"),
        FaultCase("loop_stall", _stall(1.5), _nothing, ("loop_late", "fault"),
                  note="one cycle blocks the loop for 1.5 s: the axes' watchdog (0.5 s) stops the wheels"),
        FaultCase("estop", lambda r: r.command("estop", b'{"reason": "bench"}'), _resume_and_drive, ("estop",),
                  latched=True, quick=True),
        FaultCase("malformed_estop", lambda r: r.command("estop", b'{"reason": 5, "\xff": garbage'), _resume_and_drive,
                  ("estop",), latched=True, quick=True, note="body: not JSON, not UTF-8"),
        FaultCase("estop_restart", lambda r: r.command("estop", b'{"reason": "bench"}'), _resume_and_drive, ("estop",),
                  latched=True, note="e-stop, then robotd stops and starts again: still latched until cmd/resume"),
    ]


# --------------------------------------------------------------------------- running a case
def run_case(case: FaultCase, workdir: Path) -> Record:
    """Run one case on a fresh daemon (fresh state directory); never raises for a failed case."""
    state_dir = workdir / f"state-{case.name}"
    scenario = workdir / f"corridor-{case.name}.toml"
    scenario.write_text(CORRIDOR + case.extra_world)
    sections: dict[str, Any] = {**case.sections}
    if case.camera:
        sections["camera"] = {"enabled": True}
    run = DaemonRun(sections, state_dir, scenario)
    rec = Record(case.name, False, None, None, False, False, depends_on=case.depends_on, note=case.note)
    try:
        run.start()
        cruise = max(MOVING, case.cap + 0.1) if case.stop is StopKind.CAP else MOVING
        if not wait(lambda: run.rim() > cruise, 60):
            rec.note = f"{rec.note}; the robot never drove before the fault".lstrip("; ")
            return rec
        t0 = time.time_ns()
        case.inject(run)
        threshold = 1e-3 if case.stop is StopKind.ZERO else case.cap + 0.01
        wait(lambda: run.first_event(case.expect, t0) is not None
             and (case.stop is StopKind.NONE or run.first_stop(t0, threshold) is not None), case.hold)
        _judge(case, run, rec, t0, threshold)
        if case.name == "estop_restart":
            run = _restart(run, sections, state_dir, scenario, rec)
        elif case.name == "cycle_exceptions_persistent":
            run.finished.wait(20)
            code = run.daemon.exit_code
            rec.note += f"; exit code {code}"
            rec.collision = rec.collision or run.collided()
            run = _restart(run, sections, state_dir, scenario, rec)
            run.command("goal", json.dumps({"x": 38.0, "y": 3.0}).encode())
            rec.recovered = wait(run.moving, 30)
            rec.collision = rec.collision or run.collided()
            return rec
        else:
            time.sleep(max(0.0, case.hold - (time.time_ns() - t0) / 1e9))
        if case.latched:
            t_release = time.time_ns()
            rec.held = rec.held if rec.held is not None else not run.moved_between(t0 + 300_000_000, t_release)
        case.clear(run)
        rec.recovered = wait(run.moving, 30)
        rec.collision = rec.collision or run.collided()
    except Exception as exc:  # a broken case is a failed row, not a crashed bench
        rec.note = f"{rec.note}; bench error: {type(exc).__name__}: {exc}".lstrip("; ")
    finally:
        run.stop()
    return rec


def _judge(case: FaultCase, run: DaemonRun, rec: Record, t0: int, threshold: float) -> None:
    seen = run.first_event(case.expect, t0)
    if seen is not None:
        rec.detected, rec.event = True, seen[1]
        rec.detect_ms = round(max(0.0, (seen[0] - t0) / 1e6), 1)
    if case.stop is not StopKind.NONE:
        t_stop = run.first_stop(t0, threshold)
        if t_stop is not None:
            rec.stop_ms = round((t_stop - t0) / 1e6, 1)
    rec.collision = run.collided()


def _restart(run: DaemonRun, sections: dict[str, Any], state_dir: Path, scenario: Path, rec: Record) -> DaemonRun:
    """Stop `run` and start a new daemon on the same state directory; judge what it does at start."""
    run.stop()
    again = DaemonRun(sections, state_dir, scenario).start()
    t_up = time.time_ns()
    time.sleep(3.0)
    if rec.fault == "estop_restart":
        latched = again.mode() == "estop" and again.daemon.safety_state.latched
        rec.held = latched and not again.moved_between(t_up, time.time_ns())
        rec.note += f"; after the restart: mode {again.mode()}, latch {'kept' if latched else 'LOST'}"
    else:
        rec.note += f"; restarted: mode {again.mode()}, restart hold {'on' if again.daemon.restart_hold else 'off'}"
    return again


def run_cases(selected: list[FaultCase], progress: Callable[[Record], None] | None = None) -> list[Record]:
    with tempfile.TemporaryDirectory(prefix="robotd-faults-") as tmp:
        out = []
        for case in selected:
            rec = run_case(case, Path(tmp))
            out.append(rec)
            if progress is not None:
                progress(rec)
        return out


def _row(rec: Record) -> str:
    stop = "-" if rec.stop_ms is None else f"{rec.stop_ms:.0f}"
    det = "-" if rec.detect_ms is None else f"{rec.detect_ms:.0f}"
    held = "-" if rec.held is None else ("yes" if rec.held else "NO")
    return (f"{rec.fault:28s} {'yes' if rec.detected else 'NO':8s} {rec.event or '-':14s} {det:>9s} {stop:>8s}"
            f" {held:>5s} {'yes' if rec.recovered else 'NO':9s} {'YES' if rec.collision else 'no':9s}"
            f" {rec.depends_on or ''}")


HEADER = (f"{'fault':28s} {'detected':8s} {'event':14s} {'detect_ms':>9s} {'stop_ms':>8s} {'held':>5s}"
          f" {'recovered':9s} {'collision':9s} depends_on")


def run(args: argparse.Namespace) -> int:
    root = logging.getLogger()
    if args.log:
        handler: logging.Handler = logging.FileHandler(args.log)
        handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
        root.addHandler(handler)
        root.setLevel(logging.INFO)
    elif not root.handlers:
        root.addHandler(logging.NullHandler())  # the daemons' log lines would drown the table
    selected = cases()
    if args.case:
        known = {c.name for c in selected}
        unknown = [n for n in args.case if n not in known]
        if unknown:
            print(f"robotd-bench faults: unknown case(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}",
                  file=sys.stderr)
            return 2
        selected = [c for c in selected if c.name in args.case]
    elif args.quick:
        selected = [c for c in selected if c.quick]
    print(HEADER, flush=True)
    t_start = time.monotonic()
    records = run_cases(selected, lambda r: print(_row(r), flush=True))
    print(f"{len(records)} cases in {time.monotonic() - t_start:.0f} s", flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps([asdict(r) for r in records], indent=2) + "\n")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("faults", help="the daemon on its twin through every fault: detected, stop time, recovery")
    p.add_argument("--json", metavar="FILE", help="write the records as a JSON list")
    p.add_argument("--quick", action="store_true", help="the CI subset (e-stops, CAN loss, camera lost, cycle errors)")
    p.add_argument("--case", action="append", metavar="NAME", help="run only this case (repeatable)")
    p.add_argument("--log", metavar="FILE", help="the daemons' log (default: discarded)")
    p.set_defaults(func=run)
