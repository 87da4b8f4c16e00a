"""Calibration of the hardware-in-the-loop bench: how fast is this computer, and which rates does
it keep up with?

An integrator who puts robotd on a slow robot computer measures the control step there and sets
the control rate, the motor controllers' heartbeat and encoder periods, their watchdog and the
robot's speed limits to match. The bench does the same at the start of the HIL module, on the
machine the scenarios then run on (inside the VM: the guest, whose speed varies ~3x between runs):

1. `measure_step`: the project's real `Controller.step` (robotd.planning, the one control path
   the daemon runs) with the bench's planning settings, on a fixed world (hil_field.toml's
   obstacle and a few sensor returns), driving the first leg from the start towards the goal;
   the global plan is computed once beforehand (in the daemon it runs in a worker process, off the
   loop) and the steps that re-plan are left out. Plus a fixed pure-Python loop as a speed index.
2. `period_for`, `rates_for`: the control period is `SAFETY_FACTOR` times the measured step p99
   (rounded up to `PERIOD_GRAIN`, never below the shipped 0.1 s, CalibrationError above
   `MAX_PERIOD`); every other clock is a fixed multiple of the period (the ODrive defaults at
   10 Hz: heartbeat = one period, encoder estimates = a tenth, axis watchdog = five periods; the
   twin's tick and the ultrasonic max age follow too), and the speed limits keep the distance and
   the turn per period (`DISTANCE_PER_PERIOD`, `TURN_PER_PERIOD`).

Natively (a kernel with vcan) the bench keeps the shipped 10 Hz and the ODrive defaults unless
HIL_RATES=calibrated; the calibration still runs there and is recorded.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from robotd.planning.controller import Controller
from robotd.planning.kinematics import integrate_arc
from robotd.planning.obstacles import ObstacleSet
from robotd.planning.params import ControllerParams
from robotd.planning.types import Goal, Observation

from .hil_processes import BenchRates, SpeedLimits

#: the step must take at most half a control period at its 99th percentile (the issue's target),
#: and on the bench robotd's step p99 ran 3.3x (r6, nice values) and 3.8x (r7, real-time
#: scheduling) the idle calibration's p99 (docs/hil.md, "Reliability"; 5x in r1, before the twin's
#: tick and the periodic re-plans were cut): 2 x 5. (8 = 2 x 4 until r7: robotd's p99 came to
#: 0.445 of the period in r7, too close to the 0.5 target for "every time".)
SAFETY_FACTOR = 10.0
PERIOD_GRAIN = 0.05  # [s] the period is rounded up to a multiple of this
MIN_PERIOD = 0.1  # [s] never faster than the shipped 10 Hz
MAX_PERIOD = 3.0  # [s] slower than this is no robot computer: the calibration fails instead

# per control period, as the ODrive defaults are at robotd's shipped 10 Hz (100 ms heartbeat,
# 10 ms encoder estimates, the project's 0.5 s axis watchdog)
HEARTBEAT_PERIODS = 1.0
ENCODER_PERIODS = 0.1
WATCHDOG_PERIODS = 5.0
#: the twin's tick follows its encoder period (within firmware-sim's 0.01-0.05 s): on a slow
#: computer its 100 Hz default is CPU the loop needs, and no frame is due more often anyway
MIN_TICK, MAX_TICK = 0.01, 0.05  # [s]
#: safety.ultrasonic.max_age [periods] (at least the shipped 0.5 s): the readers run between cycles
SENSOR_AGE_PERIODS = 2.0
#: the twin's sonar frames per control period, within 4-10 Hz: the A02YYUW's ~10 Hz are ray casts
#: and pty writes a slow computer's loop reads only once per period; 4 Hz keeps a frame well within
#: the perception's hold_max_age (0.5 s) and the max_age above
SONAR_FRAMES_PER_PERIOD = 4.0
MIN_SONAR_HZ, MAX_SONAR_HZ = 4.0, 10.0
#: control.max_lateness [periods]: a slow computer runs a late cycle rather than skipping it
MAX_LATENESS = 2.0
#: how far the robot may drive and turn in one control period; a command acts up to a period
#: late on a loaded computer (0.3 m/s and 0.6 rad/s at 2 Hz passed before in the VM: 0.15 m, 0.3 rad;
#: the field is wide and the safety margin grows with the distance)
DISTANCE_PER_PERIOD = 0.2  # [m]
TURN_PER_PERIOD = 0.3  # [rad]
#: the shipped limits (robotd.planning.params.RobotParams), never exceeded
V_MAX = 0.5  # [m/s]
OMEGA_MAX = 1.5  # [rad/s]
BASE_MARGIN = 0.06  # [m] the shipped safety_margin
LATE_FRACTION = 0.6  # the margin grows by what the robot covers in this fraction of a period

START = (1.5, 4.0, 0.0)  # [m, m, rad] hil_field.toml's start
GOAL = (9.5, 4.0)  # [m] its goal
#: hil_field.toml's obstacle and what the ultrasonic perception makes of the walls (small circles)
WORLD = ObstacleSet.circles([[5.5, 4.2], [3.0, 0.3], [3.0, 7.7], [6.0, 0.3]], [0.6, 0.15, 0.15, 0.15])


@dataclass(frozen=True)
class SpeedSample:
    """One measurement of this computer's speed: the controller step [ms] over `steps` steps, the
    pure-Python loop index [s for 10^5 iterations], the wall time the measurement took [s]."""

    steps: int
    step_ms_p50: float
    step_ms_p90: float
    step_ms_p99: float
    step_ms_max: float
    python_loop_s: float
    plan_s: float  # the first global plan (inline here; a worker process in the daemon)
    took_s: float

    def as_dict(self) -> dict[str, Any]:
        return {k: round(v, 4) if isinstance(v, float) else v for k, v in asdict(self).items()}


def python_loop_seconds(n: int = 100_000) -> float:
    """Wall time [s] of a fixed pure-Python loop (the host does 10^5 in ~7 ms)."""
    t0 = time.perf_counter()
    acc = 0
    for i in range(n):
        acc += i * i % 7
    elapsed = time.perf_counter() - t0
    assert acc >= 0
    return elapsed


def measure_step(planning: ControllerParams, steps: int = 40) -> SpeedSample:
    """Time `Controller.step` (its own step_ms) over `steps` steps of a drive from START towards
    GOAL on WORLD, with `planning` (the bench's [planning]) and a control period of MAX_PERIOD so
    that the dynamic window spans every admissible speed (the most candidates a step can score)."""
    t_begin = time.perf_counter()
    params = planning.model_copy(update={
        "control_period": MAX_PERIOD,
        "dwa": planning.dwa.model_copy(update={"window_time": MAX_PERIOD}),
        "global_planner": planning.global_planner.model_copy(update={"replan_period": 1e9}),
        "workspace": (0.0, 0.0, 12.0, 8.0),
    })
    controller = Controller(params)
    goal = Goal(GOAL[0], GOAL[1], tolerance=0.3)
    pose = np.array(START, dtype=float)
    wheels = np.zeros(2)
    dt = 0.25  # [s] simulated time per step: the drive advances, the step sees moving wheels
    t = 0.0
    plan_s = 0.0
    # the first plan (and a retry or two): until the controller has a path to follow
    for _ in range(20):
        cmd = controller.step(Observation(t, pose, wheels, WORLD, goal))
        if cmd.diagnostics.replanned or len(controller.global_path) == 0:
            plan_s += cmd.diagnostics.step_ms / 1e3
        if len(controller.global_path) > 0:
            break
        t += dt
    times: list[float] = []
    for _ in range(steps):
        cmd = controller.step(Observation(t, pose, wheels, WORLD, goal))
        if not cmd.diagnostics.replanned:
            times.append(cmd.diagnostics.step_ms)
        pose = integrate_arc(pose, cmd.v, cmd.omega, dt)
        wheels = np.asarray(cmd.wheel_speeds, dtype=float)
        t += dt
        if cmd.status == "goal_reached":
            break
    assert len(times) >= 5, f"only {len(times)} steps without a re-plan: the calibration drive went wrong"
    a = np.asarray(times)
    return SpeedSample(
        steps=len(times),
        step_ms_p50=float(np.percentile(a, 50)),
        step_ms_p90=float(np.percentile(a, 90)),
        step_ms_p99=float(np.percentile(a, 99)),
        step_ms_max=float(a.max()),
        python_loop_s=python_loop_seconds(),
        plan_s=plan_s,
        took_s=time.perf_counter() - t_begin,
    )


class CalibrationError(AssertionError):
    """This computer is too slow for any rate the bench accepts."""


def period_for(step_ms_p99: float, safety_factor: float = SAFETY_FACTOR) -> float:
    """The control period [s] for a measured step p99 [ms]: safety_factor x p99, rounded up to
    PERIOD_GRAIN, at least MIN_PERIOD; CalibrationError above MAX_PERIOD."""
    wanted = safety_factor * step_ms_p99 / 1e3
    period = max(MIN_PERIOD, math.ceil(wanted / PERIOD_GRAIN - 1e-9) * PERIOD_GRAIN)
    if period > MAX_PERIOD + 1e-9:
        raise CalibrationError(
            f"the controller step takes {step_ms_p99:.0f} ms (p99) here: {safety_factor:g} x that is a control period"
            f" of {wanted:.2f} s, slower than the bench's limit of {MAX_PERIOD} s"
        )
    return round(period, 6)


def limits_for(period: float) -> SpeedLimits:
    """Speed limits that keep DISTANCE_PER_PERIOD and TURN_PER_PERIOD, capped at the shipped ones;
    the safety margin grows by what the robot covers in LATE_FRACTION of a period."""
    v = min(V_MAX, DISTANCE_PER_PERIOD / period)
    omega = min(OMEGA_MAX, TURN_PER_PERIOD / period)
    return SpeedLimits(round(v, 4), round(omega, 4), round(BASE_MARGIN + LATE_FRACTION * v * period, 4))


def rates_for(period: float) -> BenchRates:
    """Every clock of the bench for a control period [s]: multiples of the period as the ODrive
    defaults are of the shipped 10 Hz (at 0.1 s this gives exactly NATIVE_RATES' clocks)."""
    return BenchRates(
        control_rate_hz=round(1.0 / period, 6),
        heartbeat_period=round(HEARTBEAT_PERIODS * period, 6),
        encoder_period=round(ENCODER_PERIODS * period, 6),
        axis_watchdog=round(WATCHDOG_PERIODS * period, 6),
        max_lateness=MAX_LATENESS,
        limits=limits_for(period),
        source="calibrated",
        tick_period=round(min(MAX_TICK, max(MIN_TICK, ENCODER_PERIODS * period)), 6),
        sensor_max_age=round(max(0.5, SENSOR_AGE_PERIODS * period), 6),
        ultrasonic_rate_hz=round(min(MAX_SONAR_HZ, max(MIN_SONAR_HZ, SONAR_FRAMES_PER_PERIOD / period)), 3),
    )


def calibrate(planning: ControllerParams, safety_factor: float = SAFETY_FACTOR) -> tuple[SpeedSample, BenchRates]:
    """Measure this computer (`measure_step` with `planning`) and derive the bench's rates."""
    sample = measure_step(planning)
    return sample, rates_for(period_for(sample.step_ms_p99, safety_factor))
