"""Plausibility of one ultrasonic sensor's readings: is this a surface, or a sensor that lies?

The A02YYUW checksum is one additive byte, so compensating byte errors pass it (2245 mm read as
2500 mm); a sensor can also stick at one value, or a line can fill with garbage. This module
doubts the readings with what physics allows, given the robot's own motion (the base_link twist
from odometry, handed in by the caller: the checker does no I/O and knows no service):

- **Jumps**: between two readings dt apart a surface's range changes by at most
  (sensor speed + `max_surface_speed`) * dt + `jump_tolerance`. A bigger step may still be real (an
  object entering or leaving the cone), so it must be confirmed by the next reading. A step
  *away* (farther, or to "nothing in range") is held back until confirmed, so that one corrupt
  frame can neither move an obstacle away nor clear it; a step *towards* is passed at once (the
  safe side) and counted as a spike if the next reading reverts. A held reading that the next
  reading does not confirm is rejected. A sensor that turned more than `jump_max_turn` between
  two readings is not judged for a jump: its cone swept over other surfaces, whose ranges may
  differ by anything (turning in place, the beam passes a disc's edge: 2.2 m, then the wall
  behind it at 3.4 m). Holding those readings back kept the range from before the turn, which
  the pipeline placed along the turned beam: a smear of phantoms.
- **Frozen**: a range that stays within `freeze_tolerance` for `freeze_count` readings while the
  sensor travelled `freeze_distance` or the robot turned `freeze_rotation` is a stuck sensor (a
  real echo jitters by millimetres; the paper's sensor: +-1 cm).
- **Rates** over `window` seconds: skipped (garbage) bytes of all bytes, bad checksums of all
  candidate frames, rejected readings of all readings; above the `max_*_ratio` the sensor is
  degraded.

The verdicts and the reasons feed `hal.health.Health` (state degraded, which the daemon treats
like stale). Units: metres, seconds, radians; the mount pose in base_link (REP-103).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from pydantic import BaseModel, ConfigDict, Field

from hal.health import RateWindow


class PlausibilityParams(BaseModel):
    """[ultrasonic.plausibility]: the limits of what a surface and a healthy line can do."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    enabled: bool = Field(True, description="doubt the readings at all")
    max_surface_speed: float = Field(
        1.0, ge=0, le=10, description="fastest a surface moves along a beam on its own [m/s]"
    )
    jump_tolerance: float = Field(0.05, ge=0, le=4, description="range noise allowed on top of motion [m]")
    frame_interval: float = Field(
        0.09, ge=0, le=1, description="shortest time between two frames of a sensor (A02YYUW: ~0.1 s); frames read "
        "together in one wake-up (a late loop) carry one stamp but were measured this far apart at least [s]"
    )
    jump_max_turn: float = Field(
        0.05, gt=0, le=math.pi, description="a sensor that turned more than this between two readings is not judged "
        "for a jump: its cone swept over other surfaces [rad]",
    )
    hold_max_age: float = Field(
        0.5, gt=0, le=5, description="a held reading with no next reading within this is dropped [s]"
    )
    freeze_tolerance: float = Field(
        0.002, ge=0, le=0.1, description="readings within this of each other are 'the same value' [m]"
    )
    freeze_count: int = Field(8, ge=2, le=1000, description="same-value readings before a freeze is judged")
    freeze_distance: float = Field(
        0.2, gt=0, le=10, description="sensor travel during a same-value run that makes it frozen [m]"
    )
    freeze_rotation: float = Field(
        0.2, gt=0, le=2 * math.pi, description="robot rotation during a same-value run that makes it frozen [rad]"
    )
    window: float = Field(2.0, gt=0, le=60, description="rates are measured over this window [s]")
    max_garbage_ratio: float = Field(0.25, gt=0, le=1, description="skipped bytes / bytes received")
    max_checksum_ratio: float = Field(0.2, gt=0, le=1, description="bad checksums / candidate frames")
    max_implausible_ratio: float = Field(0.2, gt=0, le=1, description="rejected readings / readings")
    min_samples: int = Field(8, ge=1, le=10000, description="a rate needs this many samples in the window")


class Verdict(enum.StrEnum):
    """What happens to one reading."""

    ACCEPT = "accept"  # use it
    HOLD = "hold"  # a jump away: wait for the next reading to confirm it
    REJECT = "reject"  # implausible: do not use it


class Doubt(enum.StrEnum):
    """Why a sensor is degraded (the `Health` check names)."""

    FROZEN = "frozen"
    GARBAGE_RATE = "garbage_rate"
    CHECKSUM_RATE = "checksum_rate"
    IMPLAUSIBLE_RATE = "implausible_rate"
    CAMERA_DISAGREES = "camera_disagrees"


@dataclass(frozen=True)
class Sample:
    """One reading as the checker sees it: stamp [s]; range [m], +inf for nothing within
    max_range, nan for no information (blind zone)."""

    stamp: float
    range_m: float


def _same(a: float, b: float, tol: float) -> bool:
    if math.isinf(a) or math.isinf(b):
        return a == b
    return abs(a - b) <= tol


class Plausibility:
    """The checker of one sensor. mount: (x, y, yaw) in base_link [m, m, rad].

    Call `motion(t, v, w)` with the robot's twist whenever odometry has one (v [m/s] forward,
    w [rad/s] counter-clockwise), `bytes_seen(...)` per chunk read, and `judge(sample)` per
    decoded reading; `doubts(now)` gives the current reasons by `Doubt`. `counters` counts the
    verdicts (accepted, held, rejected_jump, spikes, frozen_runs).
    """

    def __init__(self, params: PlausibilityParams, mount: tuple[float, float, float]) -> None:
        self.params = params
        self.mount = mount
        p = params
        self._garbage = RateWindow(p.window, p.min_samples * 4)
        self._checksum = RateWindow(p.window, p.min_samples)
        self._implausible = RateWindow(p.window, p.min_samples)
        self._travel = 0.0  # sensor path length since start [m]
        self._turn = 0.0  # |rotation| since start [rad]
        self._speed = 0.0  # sensor speed of the latest twist [m/s]
        self._motion_t: float | None = None
        self._twist: tuple[float, float] | None = None
        self._last: Sample | None = None  # the last accepted reading
        self._last_turn = 0.0  # `_turn` when it was accepted
        self._held: Sample | None = None
        self._held_turn = 0.0
        self._spike: tuple[Sample, float, float] | None = None  # a passed step towards, the range before it, `_turn`
        self._run_value = math.nan
        self._run_n = 0
        self._run_travel = 0.0
        self._run_turn = 0.0
        self._frozen: str | None = None
        self.counters: dict[str, int] = {
            "accepted": 0, "held": 0, "rejected_jump": 0, "spikes": 0, "frozen_runs": 0,
        }

    def restart(self) -> None:
        """A new stream (the port was reopened): forget the previous reading, a held one and the
        same-value run; the rate windows and counters are kept."""
        self._last = self._held = None
        self._spike = None
        self._run_n = 0
        self._frozen = None

    # ---------------------------------------------------------------- inputs
    def motion(self, t: float, v: float, w: float) -> None:
        """The robot's twist at time t [s] (base_link: v [m/s], w [rad/s]); non-finite: unknown."""
        if not (math.isfinite(t) and math.isfinite(v) and math.isfinite(w)):
            self._twist = None
            return
        if self._motion_t is not None and self._twist is not None:
            dt = min(max(t - self._motion_t, 0.0), 0.5)
            self._travel += self._speed * dt
            self._turn += abs(self._twist[1]) * dt
        mx, my, _ = self.mount
        self._twist = (v, w)
        self._speed = math.hypot(v - w * my, w * mx)
        self._motion_t = t

    def bytes_seen(self, now: float, received: int, skipped: int, frames: int, bad_checksums: int) -> None:
        """One chunk read from the line: bytes received and skipped, good frames and bad checksums."""
        if received:
            self._garbage.add(now, skipped, received)
        if frames or bad_checksums:
            self._checksum.add(now, bad_checksums, frames + bad_checksums)

    def judge(self, s: Sample) -> list[tuple[Sample, Verdict]]:
        """Verdicts for this reading and for a reading held before it (oldest first)."""
        p = self.params
        if not p.enabled:
            self._last = s
            return [(s, Verdict.ACCEPT)]
        out: list[tuple[Sample, Verdict]] = []
        if self._held is not None:
            held, self._held = self._held, None
            if s.stamp - held.stamp <= p.hold_max_age and self._close(held, s, self._held_turn):
                out.append((held, self._accept(held)))
            else:
                self.counters["rejected_jump"] += 1
                self._implausible.add(s.stamp, 1, 1)
                out.append((held, Verdict.REJECT))
        if self._spike is not None:
            passed, before, turn = self._spike
            self._spike = None
            if not self._close(passed, s, turn) and self._close(Sample(passed.stamp, before), s, turn):
                self.counters["spikes"] += 1
                self._implausible.add(s.stamp, 1, 0)
        last = self._last
        if math.isnan(s.range_m) or last is None or math.isnan(last.range_m) or self._close(last, s, self._last_turn):
            out.append((s, self._accept(s)))
            return out
        if s.range_m > last.range_m:  # a step away: one corrupt frame must not clear an obstacle
            self._held, self._held_turn = s, self._turn
            self.counters["held"] += 1
            out.append((s, Verdict.HOLD))
            return out
        self._spike = (s, last.range_m, self._turn)  # a step towards: the safe side, passed at once
        out.append((s, self._accept(s)))
        return out

    # ---------------------------------------------------------------- checks
    def _close(self, a: Sample, b: Sample, a_turn: float) -> bool:
        """Could one surface give a and then b (now), with the robot's motion in between? a_turn
        is `_turn` when a was read: beyond jump_max_turn since then, any change is plausible."""
        if math.isnan(a.range_m) or math.isnan(b.range_m) or self._turn - a_turn > self.params.jump_max_turn:
            return True
        if math.isinf(a.range_m) or math.isinf(b.range_m):
            return a.range_m == b.range_m
        dt = max(abs(b.stamp - a.stamp), self.params.frame_interval)
        allowed = (self._speed + self.params.max_surface_speed) * dt + self.params.jump_tolerance
        return abs(b.range_m - a.range_m) <= allowed

    def _accept(self, s: Sample) -> Verdict:
        self.counters["accepted"] += 1
        self._implausible.add(s.stamp, 0, 1)
        self._last, self._last_turn = s, self._turn
        self._freeze(s)
        return Verdict.ACCEPT

    def _freeze(self, s: Sample) -> None:
        p = self.params
        if not math.isfinite(s.range_m):
            self._run_n = 0
            self._frozen = None
            return
        if self._run_n and _same(self._run_value, s.range_m, p.freeze_tolerance):
            self._run_n += 1
        else:
            self._run_value, self._run_n = s.range_m, 1
            self._run_travel, self._run_turn = self._travel, self._turn
            self._frozen = None
        moved = self._travel - self._run_travel
        turned = self._turn - self._run_turn
        if self._run_n >= p.freeze_count and (moved >= p.freeze_distance or turned >= p.freeze_rotation):
            if self._frozen is None:
                self.counters["frozen_runs"] += 1
            self._frozen = (
                f"frozen at {s.range_m:.3f} m for {self._run_n} readings while the sensor moved "
                f"{moved:.2f} m and turned {turned:.2f} rad"
            )

    def doubts(self, now: float) -> dict[Doubt, str]:
        """The reasons to doubt this sensor right now (empty: none)."""
        p = self.params
        if not p.enabled:
            return {}
        out: dict[Doubt, str] = {}
        if self._frozen is not None:
            out[Doubt.FROZEN] = self._frozen
        for doubt, window, limit, what in (
            (Doubt.GARBAGE_RATE, self._garbage, p.max_garbage_ratio, "bytes skipped as garbage"),
            (Doubt.CHECKSUM_RATE, self._checksum, p.max_checksum_ratio, "frames with a bad checksum"),
            (Doubt.IMPLAUSIBLE_RATE, self._implausible, p.max_implausible_ratio, "readings implausible"),
        ):
            ratio = window.ratio(now)
            if ratio > limit:
                out[doubt] = f"{100 * ratio:.0f} % {what} in the last {p.window:g} s (limit {100 * limit:.0f} %)"
        return out
