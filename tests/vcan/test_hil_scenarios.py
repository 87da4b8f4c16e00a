"""Hardware-in-the-loop scenarios: firmware-sim and robotd as two processes on the vcan
interface, robotd on its real drivers (the ODrive CAN driver on SocketCAN, the A02YYUW driver on
the twin's ptys), the test watching over zenoh (a peer session robotd connects to) and recording
the bus (BusTap: python-can's candump-format Logger plus kernel time stamps in memory), with
python-can's logger and a bus-flooding third party as further processes.

One bench serves the module (every process start costs 10-30 s inside the VM): robotd starts
once and drives legs of hil_field.toml back and forth, one leg per scenario, in file order
(pytest keeps it): drive and bus traffic (start -> east end), noise (-> west end), e-stop
(-> east), command stall (-> west), controller loss (-> east; firmware-sim is killed and started
again). Each scenario sends its own goal from wherever the last one left the robot.

Waits are bounds for a slow VM. The time checks are the protocol's own deadlines, read from the
configuration (the control period, the heartbeat timeout of three heartbeat periods, the twin's
axis watchdog) and measured on the bus's kernel time stamps and robotd's zenoh time stamps,
never on how fast the test itself runs.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from robotd.service.config import load_config

from . import can_simple as cs
from . import hil_calibration
from .hil_processes import (
    FIELD,
    NATIVE_RATES,
    START_TIMEOUT,
    BenchRates,
    BusNoise,
    CanLogger,
    FirmwareSim,
    Robotd,
    child_pids,
    command_stall,
    cpu_seconds,
    free_port,
    planning_choice,
    planning_toml,
    rates_choice,
    render_robotd_config,
    scenario_at,
    sched_choice,
    thread_table,
    write_credentials,
)
from .zenoh_watch import ZenohWatch, component

pytestmark = [pytest.mark.vcan, pytest.mark.hil, pytest.mark.timeout(1500)]

START = (1.5, 4.0)  # [m] the start of hil_field.toml
EAST = (9.5, 4.0)  # [m] its goal, past its obstacle
WEST = (2.0, 4.0)  # [m] back near the start, past the obstacle again
GOAL_TOLERANCE = 0.3  # [m] goal_policy.default_tolerance
LEG_LENGTH = 10.0  # [m] a bound on one leg's path (8 m straight, plus the way around the obstacle)
STILL_TURNS_PER_S = 0.01  # |encoder velocity| below this is standing [turns/s]
HOST_COMMANDS = {cs.ESTOP, cs.SET_AXIS_STATE, cs.SET_CONTROLLER_MODE, cs.SET_INPUT_VEL, cs.SET_LIMITS, cs.CLEAR_ERRORS}
#: the third party's rates [frames/s]: other nodes' traffic, malformed frames for ours. Inside the
#: VM the flood is kept to what its 2 emulated CPUs carry next to both processes (docs/hil.md).
NOISE_RATES = {"vm": (50.0, 10.0), "native": (1000.0, 100.0)}


@dataclass(frozen=True)
class Timing:
    """The deadlines the checks use, from the configuration robotd and firmware-sim read [s], and
    the test's own bounds derived from them (waits, never speed checks)."""

    control_period: float  # 1 / control.rate_hz
    heartbeat_timeout: float  # motors.heartbeat_timeout: three heartbeat periods
    heartbeat_period: float  # the twin's (the ODrive default, 100 ms)
    watchdog_timeout: float  # the twin's axis watchdog
    nodes: tuple[int, int]  # [left, right] node ids
    v_max: float  # planning.robot.v_max [m/s]

    @classmethod
    def of(cls, config: Path, rates: BenchRates) -> Timing:
        cfg = load_config(config)
        return cls(cfg.control.period, cfg.motors.heartbeat_timeout, rates.heartbeat_period, rates.axis_watchdog,
                   cfg.motors.node_ids, cfg.planning.robot.v_max)

    @property
    def leg_timeout(self) -> float:
        """Bound for one leg [s]: three times a leg at top speed, plus a minute to plan and turn."""
        return max(240.0, 60.0 + 3.0 * LEG_LENGTH / self.v_max)

    @property
    def stall(self) -> float:
        """How long robotd stays frozen [s]: past the watchdog and its next heartbeats."""
        return command_stall(self.watchdog_timeout, self.heartbeat_period)

    @property
    def hold(self) -> float:
        """How long the test watches that nothing moves while the e-stop is latched [s]."""
        return max(8.0, 4.0 * self.control_period)


@dataclass
class Bench:
    channel: str
    tmp: Path
    out: Path
    prefix: str
    config: Path
    timing: Timing
    rates: BenchRates
    watch: ZenohWatch
    tap: cs.BusTap
    robotd: Robotd
    sims: list[FirmwareSim] = field(default_factory=list)
    figures: dict[str, Any] = field(default_factory=dict)
    started: float = field(default_factory=time.monotonic)  # [s] when the bench's processes started
    drive_record: Path | None = None  # the candump file of the drive scenario

    @property
    def sim(self) -> FirmwareSim:
        return self.sims[-1]

    def start_sim(self, scenario: Path) -> FirmwareSim:
        sim = FirmwareSim(config=self.config, scenario=scenario, channel=self.channel, link_dir=self.tmp / "sensors",
                          rates=self.rates)
        self.sims.append(sim)
        return sim

    def goal(self, target: tuple[float, float]) -> int:
        """cmd/goal to `target`; returns the zenoh mark taken just before sending it."""
        mark = self.watch.mark()
        reply = self.watch.command("goal", {"x": target[0], "y": target[1]})
        assert reply.status == "accepted", reply
        return mark

    def far_end(self) -> tuple[float, float]:
        """EAST or WEST, whichever is farther from robotd's pose: a leg long enough to act on
        whatever scenario ran before (or none: the start is next to WEST)."""
        state = self.watch.latest("state")
        assert state is not None, "no state from robotd"
        x, y = state["pose"]["x"], state["pose"]["y"]
        return max((EAST, WEST), key=lambda end: (end[0] - x) ** 2 + (end[1] - y) ** 2)

    def wait_reached(self, target: tuple[float, float], since: int) -> dict[str, Any]:
        event = self.watch.wait_for_event(
            "goal_reached", self.timing.leg_timeout, since, accept=lambda e: (e["data"]["x"], e["data"]["y"]) == pytest.approx(target)
        )
        self.assert_no_collision()
        return event

    def wait_moving(self, since: int) -> dict[str, Any]:
        """A state with the robot driving forward at > half its top speed (armed, commands flowing)."""
        return self.watch.wait_for(
            "state", lambda s: s["mode"] == "navigating" and s["velocity"]["v"] > 0.5 * self.timing.v_max,
            self.timing.leg_timeout, "the robot driving", since,
        )

    def motors_counters(self, after_ns: int | None = None) -> dict[str, int]:
        """The motors component's counters from the first health message stamped after `after_ns`
        (default: now; health comes every second)."""
        since = time.time_ns() if after_ns is None else after_ns
        health = self.watch.wait_for("health", lambda h: h["stamp_ns"] > since, 30.0, "a health message")
        return dict(component(health, "motors")["counters"])

    def assert_no_collision(self) -> None:
        hits = [line for sim in self.sims for line in sim.collisions()]
        assert not hits, hits

    def loop_counters(self) -> dict[str, int]:
        """robotd's control_loop counters (cycles, deadline_misses, ...) from the next health message."""
        since = time.time_ns()
        health = self.watch.wait_for("health", lambda h: h["stamp_ns"] > since, 30.0, "a health message")
        return dict(component(health, "control_loop")["counters"])


@dataclass
class Calibration:
    """The rates the bench runs at and the measurements they came from (hil_calibration)."""

    choice: str  # "calibrated" or "native" ($HIL_RATES)
    rates: BenchRates
    samples: list[hil_calibration.SpeedSample]  # the calibration's passes, in order
    planning: str  # $HIL_PLANNING
    speed_index_s: dict[str, float] = field(default_factory=dict)  # python_loop_seconds before each scenario

    @property
    def sample(self) -> hil_calibration.SpeedSample:
        return self.samples[-1]

    def properties(self) -> dict[str, Any]:
        """Flat name -> value pairs for the JUnit report."""
        out: dict[str, Any] = {"hil_rates": self.choice, "hil_planning": self.planning, "hil_sched": sched_choice(),
                               "safety_factor": hil_calibration.SAFETY_FACTOR}
        out.update({f"rates.{k}": v for k, v in _flat(self.rates.as_dict()).items()})
        for i, sample in enumerate(self.samples):
            out.update({f"calibration{i}.{k}": v for k, v in sample.as_dict().items()})
        return out

    def as_dict(self) -> dict[str, Any]:
        return {"choice": self.choice, "planning": self.planning, "safety_factor": hil_calibration.SAFETY_FACTOR,
                "rates": self.rates.as_dict(), "samples": [s.as_dict() for s in self.samples],
                "speed_index_s": {k: round(v, 4) for k, v in self.speed_index_s.items()}}


def _flat(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _say(config: pytest.Config, text: str) -> None:
    """A line in the test output as it happens (also with -q, and captured or not)."""
    reporter = config.pluginmanager.get_plugin("terminalreporter")
    if reporter is not None:
        reporter.write_line(f"[hil] {text}")


def _planning_for(tmp: Path, channel: str, rates: BenchRates) -> Any:
    """The [planning] robotd will run with `rates` (the bench's planning choice and speed limits)."""
    config = render_robotd_config(tmp / f"planning-{rates.control_rate_hz:g}hz.toml", channel=channel,
                                  link_dir=tmp / "sensors", zenoh_listen="tcp/127.0.0.1:7447",
                                  zenoh_credentials=write_credentials(tmp / "zenoh-credentials.txt").path,
                                  rates=rates, extra=planning_toml())
    return load_config(config).planning


@pytest.fixture(scope="module")
def calibration(request: pytest.FixtureRequest, vcan_channel: str, tmp_path_factory: pytest.TempPathFactory,
                record_testsuite_property: Any, hil_out: Path, hil_where: str) -> Calibration:
    """This computer's speed, measured before any bench process starts, and the rates from it.

    Calibrated: a first pass with the speed limits of a 0.5 s period; when it allows a shorter
    period (higher speed limits, so more candidates per step), a second pass with that period's
    limits decides (the slower of the two)."""
    tmp = tmp_path_factory.mktemp("hil-calibration")
    choice = rates_choice()
    samples: list[hil_calibration.SpeedSample] = []

    def measure(rates: BenchRates) -> hil_calibration.SpeedSample:
        sample = hil_calibration.measure_step(_planning_for(tmp, vcan_channel, rates))
        samples.append(sample)
        for key, value in sample.as_dict().items():
            record_testsuite_property(f"calibration{len(samples) - 1}.{key}", value)
        _say(request.config, f"calibration pass {len(samples) - 1}: Controller.step p50 {sample.step_ms_p50:.1f} ms, "
             f"p99 {sample.step_ms_p99:.1f} ms, max {sample.step_ms_max:.1f} ms over {sample.steps} steps; "
             f"python loop {sample.python_loop_s * 1e3:.1f} ms; took {sample.took_s:.1f} s")
        return sample

    if choice == "native":
        measure(NATIVE_RATES)
        rates = NATIVE_RATES
    else:
        guess = hil_calibration.rates_for(0.5)
        period = hil_calibration.period_for(measure(guess).step_ms_p99)  # CalibrationError: too slow
        if period < guess.control_period:
            second = measure(hil_calibration.rates_for(period))
            period = max(period, hil_calibration.period_for(second.step_ms_p99))
        rates = hil_calibration.rates_for(period)
    cal = Calibration(choice, rates, samples, planning_choice())
    for name, value in cal.properties().items():
        record_testsuite_property(name, value)
    limits = rates.limits
    _say(request.config, f"rates ({choice}, safety factor {hil_calibration.SAFETY_FACTOR:g}, scheduling {sched_choice()}): control "
         f"{rates.control_rate_hz:g} Hz (period {rates.control_period:g} s), heartbeat {rates.heartbeat_period:g} s "
         f"(timeout {rates.heartbeat_timeout:g} s), encoder {rates.encoder_period:g} s, axis watchdog "
         f"{rates.axis_watchdog:g} s, max_lateness {rates.max_lateness:g}, sonar {rates.ultrasonic_rate_hz:g} Hz"
         + (f"; v_max {limits.v_max:g} m/s, omega_max {limits.omega_max:g} rad/s, safety_margin {limits.safety_margin:g} m"
            if limits else "; shipped speed limits"))
    (hil_out / f"hil-{hil_where}-{planning_choice()}-calibration.json").write_text(json.dumps(cal.as_dict(), indent=2) + "\n")
    return cal


@pytest.fixture(scope="module")
def bench(vcan_channel: str, tmp_path_factory: pytest.TempPathFactory, hil_out: Path, hil_where: str,
          calibration: Calibration) -> Iterator[Bench]:
    tmp = tmp_path_factory.mktemp("hil-faults")
    login = write_credentials(tmp / "zenoh-credentials.txt")
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    rates = calibration.rates
    watch = ZenohWatch("hil", endpoint, login.user, login.password, lease=rates.zenoh_lease)
    config = render_robotd_config(
        tmp / "robotd.toml",
        channel=vcan_channel,
        link_dir=tmp / "sensors",
        zenoh_listen=endpoint,
        zenoh_credentials=login.path,
        rates=rates,
        extra=planning_toml(),
    )
    prefix = f"hil-{hil_where}-{planning_choice()}"
    tap = cs.BusTap(vcan_channel, hil_out / f"{prefix}-bus.log")
    summary_path = tmp / "summary.json"
    bench = None
    robotd = None
    try:
        sim = FirmwareSim(config=config, scenario=FIELD, channel=vcan_channel, link_dir=tmp / "sensors", rates=rates)
        # robotd starts while firmware-sim is still importing: it waits for the heartbeats
        # (motors.startup_timeout) and reopens the sensor links until they exist, as on a robot
        # whose controllers boot late (and it saves a process start's worth of time in the VM).
        # Its persisted safety state (the e-stop latch, the run marker) goes to a directory of
        # this bench's own ($STATE_DIRECTORY), so no earlier run's latch or crash marker applies.
        # its telemetry recorded for a post-mortem (r17 in docs/hil.md: a collision no log explained)
        robotd = Robotd(config=config, args=["--json", str(summary_path), "--record", str(hil_out / f"{prefix}-robotd.mcap")],
                        state_dir=tmp / "robotd-state")
        bench = Bench(vcan_channel, tmp, hil_out, prefix, config, Timing.of(config, rates), rates, watch, tap, robotd,
                      sims=[sim])
        bench.figures["tap_receive_buffer_bytes"] = tap.receive_buffer
        sim.wait_ready()
        watch.wait_robot_ready(START_TIMEOUT)
        yield bench
        assert robotd.stop() == 0, robotd.log_tail()
        truth = bench.sim.finish()
        assert truth["collided"] is False, truth
        bench.figures["robotd_summary"] = json.loads(summary_path.read_text())
    finally:
        if bench is not None:
            bench.figures["where"] = hil_where
            bench.figures["planning"] = planning_choice()
            bench.figures["calibration"] = calibration.as_dict()
            (hil_out / f"{prefix}.json").write_text(json.dumps(bench.figures, indent=2) + "\n")
        if robotd is not None:
            robotd.kill()
            robotd.save_logs(hil_out, prefix)
        for i, sim in enumerate(bench.sims if bench is not None else []):
            sim.kill()
            sim.save_logs(hil_out, f"{prefix}-{i}")
        tap.close()
        watch.close()


@pytest.fixture(autouse=True)
def scenario_speed(request: pytest.FixtureRequest, calibration: Calibration, record_property: Any) -> Iterator[None]:
    """Around every scenario: the VM's speed index first (a fixed pure-Python loop in the test
    process, ~0.1 s of CPU: the VM's speed drifts within a run), and afterwards robotd's own step
    times (from its states over zenoh) and deadline misses (its health counters) during the
    scenario, as JUnit properties and in the figures. Nothing here is checked: the last scenario
    checks the whole run against the targets. (The full step measurement is no longer repeated
    here: in the test process, next to the running bench, it took CPU from robotd and measured
    the test process, not robotd; robotd's own step times are the figure that counts.)"""
    if "bench" not in request.fixturenames:  # the calibration's own test
        yield
        return
    bench: Bench = request.getfixturevalue("bench")
    name = request.node.name.removeprefix("test_")
    assert bench.robotd.running, f"robotd is not running (exit status {bench.robotd.process.poll()})\n{bench.robotd.log_tail()}"
    speed_index_s = hil_calibration.python_loop_seconds()
    calibration.speed_index_s[name] = speed_index_s
    loop_before = bench.loop_counters()
    mark = bench.watch.mark()
    yield
    period_ms = 1e3 * bench.timing.control_period
    states = bench.watch.messages("state", mark)
    steps = [s["step_ms"] for s in states]
    figures: dict[str, Any] = {"python_loop_ms": round(1e3 * speed_index_s, 1)}
    if bench.robotd.running:
        loop_after = bench.loop_counters()
        cycles = loop_after["cycles"] - loop_before["cycles"]
        figures.update(cycles=cycles, deadline_misses=loop_after["deadline_misses"] - loop_before["deadline_misses"],
                       skipped_slots=loop_after["skipped_slots"] - loop_before["skipped_slots"])
    if steps:
        figures.update(step_ms_p50=round(percentile(steps, 50), 2), step_ms_p99=round(percentile(steps, 99), 2),
                       step_ms_max=round(max(steps), 2),
                       step_p99_over_period=round(percentile(steps, 99) / period_ms, 3))
    # the slowest steps and where the robot was: a tail from preemption falls anywhere, one from
    # the step's own work where it is hardest (near the obstacle, many obstacles, the QP active)
    worst = sorted(states, key=lambda st: -st["step_ms"])[:8]
    bench.figures.setdefault("worst_steps", {})[name] = [
        {"cycle": st["cycle"], "step_ms": round(st["step_ms"], 1), "mode": st["mode"],
         "x": round(st["pose"]["x"], 2), "y": round(st["pose"]["y"], 2), "v": round(st["velocity"]["v"], 3)}
        for st in worst]
    bench.figures.setdefault("scenarios", {})[name] = figures
    for key, value in figures.items():
        record_property(key, value)
    _say(request.config, f"{name}: " + ", ".join(f"{k} {v}" for k, v in figures.items()))


def heartbeat_matching(bench: Bench, node: int, after: float, state: int, error_bit: int, timeout: float = 60.0) -> cs.Frame:
    """The node's first heartbeat at or after `after` [s] with axis `state` and `error_bit` set."""

    def accept(f: cs.Frame) -> bool:
        if f.node != node or f.cmd != cs.HEARTBEAT:
            return False
        error, axis_state = f.heartbeat()
        return axis_state == state and bool(error & error_bit)

    return bench.tap.wait_for(accept, timeout, after=after)


def clear_then_closed_loop(frames: list[cs.Frame], node: int, after: float) -> tuple[cs.Frame, cs.Frame]:
    """The node's first Set_Axis_State(CLOSED_LOOP_CONTROL) after `after` and the Clear_Errors
    before it (both after `after`); AssertionError if the axis was re-armed without one."""
    arm = [f for f in cs.select(frames, node=node, cmd=cs.SET_AXIS_STATE, after=after)
           if f.axis_state_request() == cs.AXIS_CLOSED_LOOP]
    assert arm, f"node {node}: no Set_Axis_State(CLOSED_LOOP_CONTROL) after {after}"
    clears = cs.select(frames, node=node, cmd=cs.CLEAR_ERRORS, after=after, before=arm[0].t)
    assert clears, f"node {node}: re-armed at {arm[0].t:.3f} without Clear_Errors first"
    return clears[-1], arm[0]


def wheels_still_at(frames: list[cs.Frame], nodes: tuple[int, int], after: float, before: float = math.inf) -> float:
    """The time [s] from which both nodes' encoder estimates report standing wheels for good
    (the frames from `after` to `before`)."""
    times = []
    for node in nodes:
        estimates = cs.select(frames, node=node, cmd=cs.ENCODER_ESTIMATES, after=after, before=before)
        assert estimates, f"node {node}: no encoder estimates between {after} and {before}"
        moving = [f for f in estimates if abs(f.encoder()[1]) >= STILL_TURNS_PER_S]
        times.append(moving[-1].t if moving else estimates[0].t)
    return max(times)


def percentile(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values, dtype=float), q))


@pytest.mark.hil_core
def test_calibration_sets_the_rates_from_the_measured_step(calibration: Calibration, record_property: Any) -> None:
    """The bench's rates follow from the measured step as stated in hil_calibration (calibrated),
    or are the shipped 10 Hz and ODrive defaults (native); the figures go to the JUnit report."""
    for name, value in calibration.properties().items():
        record_property(name, value)
    rates, sample = calibration.rates, calibration.sample
    assert sample.steps >= 5 and sample.step_ms_p99 > 0.0, sample
    if calibration.choice == "native":
        assert rates == NATIVE_RATES
        return
    period = rates.control_period
    needed = max(hil_calibration.SAFETY_FACTOR * s.step_ms_p99 / 1e3 for s in calibration.samples)
    assert needed <= period + 1e-9 and hil_calibration.MIN_PERIOD <= period <= hil_calibration.MAX_PERIOD, (needed, rates)
    assert period <= max(hil_calibration.MIN_PERIOD, needed + hil_calibration.PERIOD_GRAIN) + 1e-9, (needed, rates)
    # the rate is kept to 6 decimals (1/2.9 s -> 0.344828 Hz, so 1/rate is 1.2e-6 off 2.9 s: r10
    # failed here on approx's default 1e-6), hence the relative tolerance of 1e-5
    assert rates.heartbeat_period == pytest.approx(hil_calibration.HEARTBEAT_PERIODS * period, rel=1e-5)
    assert rates.encoder_period == pytest.approx(hil_calibration.ENCODER_PERIODS * period, rel=1e-5)
    assert rates.axis_watchdog == pytest.approx(hil_calibration.WATCHDOG_PERIODS * period, rel=1e-5)
    assert rates.limits is not None
    assert rates.limits.v_max * period <= hil_calibration.DISTANCE_PER_PERIOD + 1e-3
    assert rates.limits.omega_max * period <= hil_calibration.TURN_PER_PERIOD + 1e-3


@pytest.mark.hil_core
def test_drive_start_to_goal_without_collision_reported_over_zenoh(bench: Bench) -> None:
    """drive: hil_field.toml from its start to its goal, around the obstacle; python-can's logger
    records the bus meanwhile (checked by the next test)."""
    logger = CanLogger(channel=bench.channel, path=bench.out / f"{bench.prefix}-drive.log")
    try:
        logger.wait_ready()
        loop_before = bench.loop_counters()
        mark = bench.goal(EAST)
        reached = bench.wait_reached(EAST, mark)
        loop_after = bench.loop_counters()
    finally:
        if logger.running:
            bench.drive_record = logger.finish()
        logger.save_logs(bench.out, bench.prefix)
    accepted = bench.watch.events("goal_accepted", mark)
    assert accepted and accepted[0]["data"]["source"] == "cmd/goal", accepted
    assert reached["stamp_ns"] > accepted[0]["stamp_ns"]
    states = bench.watch.messages("state", mark)
    arrived = [s for s in states if s["mode"] == "goal_reached"]
    assert arrived and arrived[0]["distance_to_goal"] <= GOAL_TOLERANCE, {s["mode"] for s in states}
    assert not bench.watch.events("fault", mark), bench.watch.events("fault", mark)
    # the twin's own account (the other process): at its goal, no contact
    assert bench.sim.stderr.wait_for(lambda t: "goal reached at" in t, 30.0) is not None, bench.sim.log_tail()
    bench.assert_no_collision()
    travelled = [s["pose"] for s in states]
    assert math.dist((travelled[0]["x"], travelled[0]["y"]), START) < 0.5
    assert max(abs(p["y"] - START[1]) for p in travelled) > 0.5, "drove through the obstacle's line, not around it"
    # the step-time distribution and deadline misses over the drive (states carry each cycle's step)
    driving = [s for s in states if s["stamp_ns"] <= reached["stamp_ns"]]
    steps = [s["step_ms"] for s in driving]
    cycles = loop_after["cycles"] - loop_before["cycles"]
    misses = loop_after["deadline_misses"] - loop_before["deadline_misses"]
    bench.figures["drive"] = {
        "time_s": round((reached["stamp_ns"] - accepted[0]["stamp_ns"]) / 1e9, 2),
        "cycles": cycles,
        "step_ms_p50": round(percentile(steps, 50), 2),
        "step_ms_p99": round(percentile(steps, 99), 2),
        "step_ms_max": round(max(steps), 2),
        "deadline_misses": misses,
        "deadline_miss_rate": round(misses / max(cycles, 1), 4),
        "overruns": loop_after["overruns"] - loop_before["overruns"],
        "skipped_slots": loop_after["skipped_slots"] - loop_before["skipped_slots"],
    }


@pytest.mark.hil_core
def test_bus_traffic_set_input_vel_at_the_control_rate_and_heartbeats_from_both_nodes(bench: Bench) -> None:
    """bus traffic, from the candump-format file python-can's logger wrote during the drive."""
    assert bench.drive_record is not None, "the drive scenario left no record"
    lines = bench.drive_record.read_text().splitlines()
    assert lines and lines[0].startswith("(") and "#" in lines[0], lines[:1]  # candump -L: (time) iface id#data
    frames = cs.read_candump(bench.drive_record)
    rate = 1.0 / bench.timing.control_period
    heartbeat_rate = 1.0 / bench.timing.heartbeat_period
    figures: dict[str, float] = {}
    for node in bench.timing.nodes:
        armed = [f.t for f in cs.select(frames, node=node, cmd=cs.HEARTBEAT) if f.heartbeat()[1] == cs.AXIS_CLOSED_LOOP]
        assert armed, f"node {node} never reported CLOSED_LOOP_CONTROL"
        commands = cs.select(frames, node=node, cmd=cs.SET_INPUT_VEL, after=armed[0], before=armed[-1])
        assert len(commands) >= 20, f"node {node}: {len(commands)} Set_Input_Vel while armed"
        measured = cs.rate_hz(commands)
        figures[f"set_input_vel_hz.node{node}"] = round(measured, 3)
        figures[f"set_input_vel_max_gap_s.node{node}"] = round(max(b.t - a.t for a, b in itertools.pairwise(commands)), 3)
        assert 0.9 * rate <= measured <= 1.1 * rate, f"node {node}: Set_Input_Vel at {measured:.2f} Hz, not {rate:g} Hz +-10 %"
        heartbeats = cs.select(frames, node=node, cmd=cs.HEARTBEAT)
        hb = cs.rate_hz(heartbeats)
        figures[f"heartbeat_hz.node{node}"] = round(hb, 3)
        assert 0.9 * heartbeat_rate <= hb <= 1.1 * heartbeat_rate, f"node {node}: heartbeats at {hb:.2f} Hz"
        assert cs.select(frames, node=node, cmd=cs.ENCODER_ESTIMATES), f"node {node}: no encoder estimates"
    # forward driving: the left motor turns forward, the mirrored right one backward (commands
    # above half the fastest one: a fixed 0.1 turns/s found none at r10's 0.069 m/s)
    fastest = max(abs(c.input_vel()) for c in cs.select(frames, cmd=cs.SET_INPUT_VEL))
    moving = [c for c in cs.select(frames, cmd=cs.SET_INPUT_VEL) if abs(c.input_vel()) > 0.5 * fastest > 0.0]
    left, right = bench.timing.nodes
    assert sum(c.input_vel() for c in moving if c.node == left) > 0 > sum(c.input_vel() for c in moving if c.node == right)
    bench.figures["bus"] = figures


def test_noise_on_the_bus_leaves_control_unaffected_and_is_counted(bench: Bench, hil_where: str) -> None:
    """A third process floods the bus with other nodes' frames and malformed frames for ours."""
    nodes = bench.timing.nodes
    before = bench.motors_counters()
    other_rate, malformed_rate = NOISE_RATES[hil_where]
    noise = BusNoise(channel=bench.channel, other_rate=other_rate, malformed_rate=malformed_rate, our_nodes=nodes)
    try:
        noise.wait_ready()
        t_start = time.time()
        mark = bench.goal(WEST)
        reached = bench.wait_reached(WEST, mark)
        t_reached = reached["stamp_ns"] / 1e9
    finally:
        sent = noise.finish()
        noise.save_logs(bench.out, bench.prefix)
    t_end = time.time()
    after = bench.motors_counters(after_ns=int((t_end + 0.5) * 1e9))
    assert sent["malformed"] > 0 and sent["other"] > 0 and sent["send_errors"] == 0, sent
    # the bus carried them (the tap's own count: our node ids, not a well-formed device message)
    frames = bench.tap.frames(after=t_start - 1.0)
    ours_malformed = [
        f for f in frames
        if f.node in nodes and (f.cmd == 0x1F or (f.cmd == cs.HEARTBEAT and len(f.data) < 8)
                                or (f.cmd == cs.ENCODER_ESTIMATES and (len(f.data) != 8 or math.isnan(f.encoder()[0]))))
    ]
    assert len(ours_malformed) == sent["malformed"], (len(ours_malformed), sent)
    # robotd counted every one of them, by kind, and every frame of the other nodes (health over zenoh)
    delta = {k: after.get(k, 0) - before.get(k, 0) for k in set(after) | set(before)}
    kinds = sent["malformed_by_kind"]
    assert delta.get("malformed", 0) == sent["malformed"], (delta, sent)
    assert delta.get("malformed.wrong_length", 0) == kinds["heartbeat_3_bytes"] + kinds["encoder_4_bytes"], delta
    assert delta.get("malformed.non_finite", 0) == kinds["encoder_nan"], delta
    assert delta.get("malformed.unknown_command", 0) == kinds["unknown_command"], delta
    assert delta.get("other_node_frames", 0) == sent["other"], (delta, sent)
    # control unaffected: no fault, the goal reached, commands at the control rate while driving
    assert not bench.watch.events("fault", mark), bench.watch.events("fault", mark)
    rate = 1.0 / bench.timing.control_period
    for node in nodes:
        driving = [f for f in cs.select(frames, node=node, cmd=cs.SET_INPUT_VEL, before=t_reached) if f.input_vel() != 0.0]
        assert len(driving) >= 20, f"node {node}: {len(driving)} moving commands"
        window = cs.select(frames, node=node, cmd=cs.SET_INPUT_VEL, after=driving[0].t, before=driving[-1].t + 1e-6)
        measured = cs.rate_hz(window)
        bench.figures[f"noise.set_input_vel_hz.node{node}"] = round(measured, 3)
        assert 0.9 * rate <= measured <= 1.1 * rate, f"node {node}: Set_Input_Vel at {measured:.2f} Hz under noise"
    bench.figures["noise.sent"] = sent


def test_estop_over_zenoh_stops_the_wheels_and_holds_until_resume(bench: Bench) -> None:
    nodes, period = bench.timing.nodes, bench.timing.control_period
    mark = bench.goal(EAST)
    bench.wait_moving(mark)
    t_request = time.time()
    reply = bench.watch.command("estop", {"reason": "hil test"})
    assert reply.status == "accepted", reply
    # Estop frames to both axes within one control period of the request
    def estop_of(node: int) -> cs.Frame:
        return bench.tap.wait_for(lambda f: f.node == node and f.cmd == cs.ESTOP, 30.0, after=t_request)

    estops = {n: estop_of(n) for n in nodes}
    latency = max(f.t for f in estops.values()) - t_request
    bench.figures["estop.request_to_frames_s"] = round(latency, 4)
    assert latency <= period, f"Estop frames {latency:.3f} s after cmd/estop"
    for n in nodes:  # the axes disarm at once: their heartbeats say IDLE with ESTOP_REQUESTED
        heartbeat_matching(bench, n, estops[n].t, cs.AXIS_IDLE, cs.ERROR_ESTOP_REQUESTED)
    bench.watch.wait_for_event("estop", 30.0, mark)
    bench.watch.wait_for("state", lambda s: s["mode"] == "estop", 30.0, "state mode estop", mark)
    # latched: a goal is refused, nothing re-arms, the wheels stand
    refused = bench.watch.command("goal", {"x": EAST[0], "y": EAST[1]})
    assert refused.status == "rejected" and "e-stop" in refused.reason, refused
    time.sleep(bench.timing.hold)  # watching that nothing happens, not timing anything
    frames = bench.tap.frames(after=t_request)
    t_estop = min(f.t for f in estops.values())
    still = wheels_still_at(frames, nodes, t_estop)
    bench.figures["estop.frames_to_wheels_still_s"] = round(still - t_estop, 3)
    assert still < frames[-1].t - 1.0, "the wheels did not come to a stop"
    after_estop = [f for f in frames if f.t > t_estop]
    assert not [f for f in after_estop if f.cmd == cs.SET_AXIS_STATE and f.axis_state_request() == cs.AXIS_CLOSED_LOOP]
    assert all(f.input_vel() == 0.0 for f in after_estop if f.cmd == cs.SET_INPUT_VEL), "motion commanded while e-stopped"
    # resume: released, still idle until a goal, then re-armed through Clear_Errors + closed loop
    mark = bench.watch.mark()
    t_resume = time.time()
    assert bench.watch.command("resume").status == "accepted"
    bench.watch.wait_for_event("resumed", 30.0, mark)
    time.sleep(1.0)
    idle = bench.tap.frames(after=t_resume)
    assert not [f for f in idle if f.cmd == cs.SET_AXIS_STATE and f.axis_state_request() == cs.AXIS_CLOSED_LOOP], "armed without a goal"
    t_goal = time.time()
    mark = bench.goal(EAST)
    bench.wait_reached(EAST, mark)
    for n in nodes:
        clear_then_closed_loop(bench.tap.frames(after=t_goal), n, t_goal)


def test_command_stall_the_watchdog_disarms_and_robotd_rearms_explicitly(bench: Bench) -> None:
    nodes, timing = bench.timing.nodes, bench.timing
    slack = 0.05 + 2.0 * bench.rates.tick_period
    target = bench.far_end()
    mark = bench.goal(target)
    bench.wait_moving(mark)
    loop_before = bench.loop_counters()
    t_freeze = time.time()
    bench.robotd.freeze()  # SIGSTOP: robotd's computer hangs; nothing feeds the axes' watchdog
    try:
        expired = {n: heartbeat_matching(bench, n, t_freeze, cs.AXIS_IDLE, cs.ERROR_WATCHDOG_TIMER_EXPIRED) for n in nodes}
        for n in nodes:
            fed = [f for f in cs.select(bench.tap.frames(after=t_freeze - 5.0), node=n, before=expired[n].t)
                   if f.cmd in HOST_COMMANDS]
            assert fed, f"node {n}: no command before the watchdog expired"
            expiry = expired[n].t - fed[-1].t
            bench.figures[f"stall.last_command_to_watchdog_heartbeat_s.node{n}"] = round(expiry, 3)
            # the watchdog fires after its timeout, not before; the next heartbeat tells
            # (+ two of the twin's ticks: it checks its watchdog and sends heartbeats on its tick)
            assert timing.watchdog_timeout <= expiry <= timing.watchdog_timeout + timing.heartbeat_period + slack, (
                f"node {n}: disarmed {expiry:.3f} s after robotd's last command (watchdog {timing.watchdog_timeout} s)")
        time.sleep(max(0.0, t_freeze + timing.stall - time.time()))
    finally:
        t_thaw = time.time()
        bench.robotd.thaw()
    # the deadline misses the freeze itself caused: the late cycle at the thaw and those that catch
    # up with the schedule (counted from the last health before the freeze to one 3 periods after
    # the thaw); the whole-run check leaves these out (docs/hil.md, "Changed checks")
    time.sleep(3.0 * timing.control_period)
    loop_after = bench.loop_counters()
    bench.figures["stall.induced_deadline_misses"] = loop_after["deadline_misses"] - loop_before["deadline_misses"]
    bench.figures["stall.induced_cycles"] = loop_after["cycles"] - loop_before["cycles"]
    assert sum("WATCHDOG_TIMER_EXPIRED" in line for line in bench.sim.axis_log()) >= 2, bench.sim.axis_log()
    frames = bench.tap.frames(after=t_freeze)
    # the freeze's frames only: once thawed, robotd re-arms and drives on (within the sleep above
    # when it is quick, or before a late test process reads the frames); the wheels coast for a
    # while after the watchdog, and the last two encoder estimates before the thaw show them standing
    still = wheels_still_at(frames, nodes, t_freeze, before=t_thaw)
    assert still <= t_thaw - 2.0 * bench.rates.encoder_period, (
        f"the wheels still turned {t_thaw - still:.3f} s before the thaw: they did not stop while robotd was frozen")
    # robotd notices and reports it
    fault = bench.watch.wait_for_event("fault", 60.0, mark)
    assert fault["stamp_ns"] / 1e9 >= t_thaw - 0.05, f"a fault before the stall: {fault}"
    bench.watch.wait_for(
        "health",
        lambda h: "WATCHDOG_TIMER_EXPIRED" in (component(h, "motors").get("fault") or ""),
        60.0, "health naming the watchdog", mark,
    )
    bench.watch.wait_for_event("fault_cleared", timing.leg_timeout, mark)
    bench.wait_reached(target, mark)
    # re-armed only through Clear_Errors, then Set_Axis_State(CLOSED_LOOP_CONTROL)
    frames = bench.tap.frames(after=t_freeze)
    for n in nodes:
        _, arm = clear_then_closed_loop(frames, n, t_thaw)
        armed_again = [f for f in cs.select(frames, node=n, cmd=cs.HEARTBEAT, after=expired[n].t, before=arm.t)
                       if f.heartbeat()[1] == cs.AXIS_CLOSED_LOOP]
        assert not armed_again, f"node {n}: armed before robotd's Set_Axis_State"


def test_controller_loss_stops_reports_and_recovers_when_it_returns(bench: Bench) -> None:
    nodes, timing = bench.timing.nodes, bench.timing
    mark = bench.goal(EAST)
    bench.wait_moving(mark)
    reconfigures_before = bench.motors_counters().get("supervisor.reconfigures", 0)
    t_kill = time.time()
    bench.sim.kill()  # SIGKILL: the controllers vanish mid-drive, nothing said on the bus
    fault = bench.watch.wait_for_event("fault", 60.0, mark, accept=lambda e: "heartbeat lost" in e["message"])
    last_heartbeat = max(f.t for f in cs.select(bench.tap.frames(after=t_kill - 2.0), cmd=cs.HEARTBEAT))
    detection = fault["stamp_ns"] / 1e9 - last_heartbeat
    bench.figures["loss.last_heartbeat_to_fault_event_s"] = round(detection, 3)
    # lost after three missed heartbeats (heartbeat_timeout), noticed by the next control cycle
    limit = timing.heartbeat_timeout + timing.heartbeat_period + timing.control_period
    assert detection <= limit, f"fault {detection:.3f} s after the last heartbeat (limit {limit:.2f} s)"
    bench.watch.wait_for("state", lambda s: s["mode"] == "fault", 30.0, "state mode fault", mark)
    bench.watch.wait_for("health", lambda h: component(h, "motors")["state"] == "fault", 30.0, "health motors fault", mark)
    time.sleep(max(1.0, 3.0 * timing.control_period))  # a few cycles' commands (waiting, not timing)
    zero_window = bench.tap.frames(after=fault["stamp_ns"] / 1e9 + timing.control_period)
    commands = [f for f in zero_window if f.cmd == cs.SET_INPUT_VEL]
    assert commands, "robotd stopped commanding (it must keep sending zero)"
    assert all(f.input_vel() == 0.0 for f in commands), "non-zero command while the controllers are gone"
    # the robot stands where the controllers left it: the twin starts again there
    latest = bench.watch.latest("state")
    assert latest is not None, "no state from robotd"
    pose = latest["pose"]
    t_restart = time.time()
    bench.start_sim(scenario_at(bench.tmp / "restart.toml", pose["x"], pose["y"], pose["yaw"])).wait_ready()
    bench.watch.wait_for_event("fault_cleared", timing.leg_timeout, mark)
    bench.wait_reached(EAST, mark)
    # re-configured (control mode, limits) and re-armed through Clear_Errors + closed loop
    frames = bench.tap.frames(after=t_restart)
    for n in nodes:
        _, arm = clear_then_closed_loop(frames, n, t_restart)
        assert cs.select(frames, node=n, cmd=cs.SET_CONTROLLER_MODE, before=arm.t), f"node {n}: not re-configured"
        assert cs.select(frames, node=n, cmd=cs.SET_LIMITS, before=arm.t), f"node {n}: limits not sent again"
    assert bench.motors_counters().get("supervisor.reconfigures", 0) > reconfigures_before


def test_the_loop_kept_the_calibrated_rate_over_the_whole_run(bench: Bench, calibration: Calibration,
                                                              record_property: Any, request: pytest.FixtureRequest) -> None:
    """The targets the rates were chosen for, over every cycle robotd ran so far (its health
    counters: all scenarios, the command stall's frozen seconds included): the controller step's
    99th percentile within half a control period, deadline misses at most 1 % of the cycles - not
    counting the misses the command stall's SIGSTOP itself caused (measured there: the late cycle
    at the thaw and the catch-up; every cycle still counts in the step percentiles and the total)."""
    loop = bench.loop_counters()
    period_us = 1e6 * bench.timing.control_period
    induced = int(bench.figures.get("stall.induced_deadline_misses", 0))  # by the test's SIGSTOP, not the loop
    misses = loop["deadline_misses"] - induced
    figures = {
        "cycles": loop["cycles"],
        "deadline_misses": loop["deadline_misses"],
        "deadline_misses_stall_induced": induced,
        "deadline_misses_own": misses,
        "deadline_miss_rate": round(misses / max(loop["cycles"], 1), 4),
        "skipped_slots": loop["skipped_slots"],
        "step_ms_p50": loop["step_us_p50"] / 1e3,
        "step_ms_p99": loop["step_us_p99"] / 1e3,
        "cycle_ms_p50": loop["cycle_us_p50"] / 1e3,
        "cycle_ms_p99": loop["cycle_us_p99"] / 1e3,
        "step_p99_over_period": round(loop["step_us_p99"] / period_us, 3),
        "calibrated_step_ms_p99": round(calibration.sample.step_ms_p99, 2),
    }
    # where the (two emulated) CPUs went: the processes' own CPU time since they started [s]
    workers = [cpu_seconds(pid) for pid in child_pids(bench.robotd.pid)]
    cpu = {"robotd": cpu_seconds(bench.robotd.pid), "robotd_children": sum(c for c in workers if c is not None),
           "firmware_sim_now": cpu_seconds(bench.sim.pid), "test_process": sum(os.times()[:2]),
           "bench_wall_s": time.monotonic() - bench.started}
    figures.update({f"cpu_s.{k}": round(v, 1) for k, v in cpu.items() if v is not None})
    bench.figures["whole_run"] = figures
    # per thread (name, policy, CPU): where each process's CPU went and the scheduling it ran with
    bench.figures["threads"] = {
        "sched": sched_choice(),
        "robotd": thread_table(bench.robotd.pid),
        "robotd_children": {str(pid): thread_table(pid) for pid in child_pids(bench.robotd.pid)},
        "firmware_sim_now": thread_table(bench.sim.pid),
        "test_process": thread_table(os.getpid()),
    }
    for who in ("robotd", "firmware_sim_now", "test_process"):
        rows = sorted(bench.figures["threads"][who], key=lambda r: -r["cpu_s"])[:6]
        _say(request.config, f"threads of {who}: " + ", ".join(
            f"{r['name']}[{r['policy']}{r['rt_priority'] or ''}/n{r['nice']}] {r['cpu_s']:.1f} s" for r in rows))
    for key, value in figures.items():
        record_property(key, value)
    assert loop["cycles"] > 0, loop
    assert loop["step_us_p99"] <= 0.5 * period_us, (
        f"step p99 {loop['step_us_p99'] / 1e3:.1f} ms > half the control period ({period_us / 2e3:.0f} ms): {figures}")
    assert misses <= 0.01 * loop["cycles"], f"deadline misses above 1 % of the cycles: {figures}"
