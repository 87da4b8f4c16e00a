"""Timing of the control loop: the absolute schedule and the statistics of every cycle.

Schedule: slot k starts at ``start + k * period`` (no drift: a slow cycle delays the next one
but not the grid). A cycle that would start more than ``max_lateness`` periods after its slot is
not run late; the loop goes on with the newest slot that is at most that late (or else the next
one), and the skipped slots are counted. Words used throughout (health, summary, docs):

- cycle time: from the start of a cycle's work to its end [ms];
- step time: the controller's `step` alone [ms];
- overrun: a cycle whose cycle time exceeded the period;
- deadline miss: a cycle that ended later than ``slot + deadline`` (from running long or from
  starting late); the systemd watchdog is not pinged for it;
- skipped slot: a slot that never ran because the loop was too far behind.

Times are seconds of one monotonic clock (the asyncio loop's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


class CycleSchedule:
    """Slots on an absolute grid. `due` is the current slot's start time [s]."""

    def __init__(self, start: float, period: float, max_lateness: float = 0.5) -> None:
        if not (period > 0 and max_lateness >= 0 and math.isfinite(start)):
            raise ValueError("period must be > 0, max_lateness >= 0, start finite")
        self.start = start
        self.period = period
        self.max_lateness = max_lateness
        self.k = 0

    @property
    def due(self) -> float:
        return self.start + self.k * self.period

    def advance(self, now: float) -> int:
        """Move to the next slot (skipping those too far in the past); returns the slots skipped."""
        self.k += 1
        allowed = self.max_lateness * self.period
        if now - self.due <= allowed:
            return 0
        latest = math.floor((now - self.start) / self.period + 1e-9)  # the newest slot already begun
        target = latest if now - (self.start + latest * self.period) <= allowed else latest + 1
        skipped = max(0, target - self.k)
        self.k += skipped
        return skipped


class _Ring:
    """The last `size` samples, for percentiles without unbounded memory."""

    def __init__(self, size: int) -> None:
        self._data = np.zeros(size)
        self._n = 0

    def add(self, value: float) -> None:
        self._data[self._n % len(self._data)] = value
        self._n += 1

    def values(self) -> np.ndarray:
        return self._data[: min(self._n, len(self._data))]

    def percentile(self, q: float) -> float | None:
        v = self.values()
        return float(np.percentile(v, q)) if len(v) else None


@dataclass
class CycleRecord:
    """One finished cycle: cycle_ms, step_ms [ms]; late: ended after its deadline; overran: cycle_ms > period."""

    cycle_ms: float
    step_ms: float
    deadline_missed: bool
    overran: bool


class LoopStats:
    """Counts and percentiles of the loop's cycles (percentiles over the last `window` cycles)."""

    def __init__(self, period: float, deadline: float, window: int = 36_000) -> None:
        self.period = period
        self.deadline = deadline
        self.cycles = 0
        self.overruns = 0
        self.deadline_misses = 0
        self.skipped_slots = 0
        self.last_cycle_ms = 0.0
        self.max_cycle_ms = 0.0
        self.max_step_ms = 0.0
        self.adopting_cycles = 0
        self._cycle = _Ring(window)
        self._step = _Ring(window)
        self._step_plain = _Ring(window)  # the steps of cycles that adopted no global plan

    def record(self, slot: float, started: float, ended: float, step_ms: float, adopted: bool = False) -> CycleRecord:
        """Account one cycle: its slot time, when its work started and ended [s], the step [ms];
        adopted: the step took on a new global plan (inline, or the planner worker's)."""
        cycle_ms = max(0.0, (ended - started) * 1e3)
        step_ms = step_ms if math.isfinite(step_ms) and step_ms >= 0 else 0.0
        missed = ended - slot > self.deadline
        overran = cycle_ms > self.period * 1e3
        self.cycles += 1
        self.overruns += overran
        self.deadline_misses += missed
        self.last_cycle_ms = cycle_ms
        self.max_cycle_ms = max(self.max_cycle_ms, cycle_ms)
        self.max_step_ms = max(self.max_step_ms, step_ms)
        self._cycle.add(cycle_ms)
        self._step.add(step_ms)
        if adopted:
            self.adopting_cycles += 1
        else:
            self._step_plain.add(step_ms)
        return CycleRecord(cycle_ms, step_ms, missed, overran)

    def skipped(self, n: int) -> None:
        self.skipped_slots += n

    def cycle_ms(self, q: float) -> float | None:
        """The q-th percentile of the cycle time [ms] (None before the first cycle)."""
        return self._cycle.percentile(q)

    def step_ms(self, q: float) -> float | None:
        """The q-th percentile of the controller step time [ms]."""
        return self._step.percentile(q)

    def step_ms_without_adoption(self, q: float) -> float | None:
        """The q-th percentile of the step time [ms] over the cycles that adopted no global plan."""
        return self._step_plain.percentile(q)

    def counters(self) -> dict[str, int]:
        """Integer view for the health telemetry (times in microseconds)."""
        out = {
            "cycles": self.cycles,
            "overruns": self.overruns,
            "deadline_misses": self.deadline_misses,
            "skipped_slots": self.skipped_slots,
            "adopting_cycles": self.adopting_cycles,
        }
        for name, ring in (("cycle", self._cycle), ("step", self._step), ("step_without_adoption", self._step_plain)):
            for q in (50, 99):
                value = ring.percentile(q)
                if value is not None:
                    out[f"{name}_us_p{q}"] = round(value * 1e3)
        return out
