"""Health of one driver: when it last heard from its device, what it dropped, whether it faulted,
and whether the data it delivers is doubted.

Every driver owns one `Health` and updates it from its I/O path; the daemon reads snapshots for
the safety logic and the `health` telemetry. Times are `time.monotonic()` seconds.

States (`HealthState`, in order of precedence): fault (the device or port failed), down (never
heard from), stale (no fresh data), degraded (data arrives but is doubted: implausible values,
a frozen value while the robot moves, high garbage or rejection rates), ok. A degraded component
is treated by the daemon like a stale one (its stale-sensor policy applies).
"""

from __future__ import annotations

import enum
import threading
import time
from collections import Counter, deque
from dataclasses import dataclass, field
from typing import Any


class HealthState(enum.StrEnum):
    """A component's health; the values are what the telemetry carries."""

    OK = "ok"
    STALE = "stale"
    DEGRADED = "degraded"
    FAULT = "fault"
    DOWN = "down"


State = HealthState


@dataclass
class RateWindow:
    """Rejected / total counts over the last `window` seconds.

    `add(now, rejected, total)` records one batch (e.g. one judged frame: 1 of 1 or 0 of 1; one
    chunk of serial bytes: skipped of received). `ratio()` is the rejected fraction (0 while the
    window holds fewer than `min_samples` in total). At most `max_entries` batches are held.
    """

    window: float = 2.0
    min_samples: int = 5
    max_entries: int = 4096
    _events: deque[tuple[float, int, int]] = field(default_factory=deque, repr=False)
    _rejected: int = 0
    _total: int = 0

    def add(self, now: float, rejected: int, total: int = 1) -> None:
        self._events.append((now, int(rejected), int(total)))
        self._rejected += int(rejected)
        self._total += int(total)
        while len(self._events) > self.max_entries:
            self._pop()
        self._trim(now)

    def _pop(self) -> None:
        _, r, n = self._events.popleft()
        self._rejected -= r
        self._total -= n

    def _trim(self, now: float) -> None:
        start = now - self.window
        while self._events and self._events[0][0] < start:
            self._pop()

    def counts(self, now: float) -> tuple[int, int]:
        """(rejected, total) within the window ending at now."""
        self._trim(now)
        return self._rejected, self._total

    def ratio(self, now: float) -> float:
        rejected, total = self.counts(now)
        return rejected / total if total >= self.min_samples and total > 0 else 0.0


@dataclass
class Health:
    """name: component name; stale_after: seconds without an update before the data is stale.

    Degradation: `set_degraded(check, reason)` / `clear_degraded(check)` from a plausibility check
    (several checks may doubt the data at once), and `judge()` for a rejection rate: the data is
    degraded while more than `reject_ratio` of the judgements of the last `reject_window` seconds
    were rejections (at least `reject_min_samples` judgements).
    """

    name: str
    stale_after: float
    last_update: float | None = None
    fault: str | None = None
    counters: Counter[str] = field(default_factory=Counter)
    reject_window: float = 2.0
    reject_ratio: float = 0.5
    reject_min_samples: int = 5
    _degraded: dict[str, str] = field(default_factory=dict, repr=False)
    _rejections: RateWindow | None = field(default=None, repr=False)
    _last_reject_reason: str = field(default="", repr=False)
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False, compare=False)

    def mark_update(self, now: float | None = None) -> None:
        """Record that good data arrived."""
        with self._lock:
            self.last_update = time.monotonic() if now is None else now
            self.counters["updates"] += 1

    def count(self, key: str, n: int = 1) -> None:
        """Count an event, e.g. "malformed", "bad_checksum", "dropped", "out_of_range"."""
        with self._lock:
            self.counters[key] += n

    def set_fault(self, reason: str) -> None:
        with self._lock:
            self.fault = reason

    def clear_fault(self) -> None:
        with self._lock:
            self.fault = None

    # ---------------------------------------------------------------- doubt
    def set_degraded(self, check: str, reason: str) -> None:
        """A named check doubts the data (e.g. "frozen", "garbage_rate"), with a reason for people."""
        with self._lock:
            self._degraded[check] = reason

    def clear_degraded(self, check: str) -> None:
        with self._lock:
            self._degraded.pop(check, None)

    def judge(self, accepted: bool, reason: str = "", now: float | None = None) -> None:
        """Record whether a consumer (e.g. perception) accepted one piece of this component's
        data; rejections are also counted under "rejected"."""
        t = time.monotonic() if now is None else now
        with self._lock:
            if self._rejections is None:
                self._rejections = RateWindow(self.reject_window, self.reject_min_samples)
            self._rejections.add(t, int(not accepted), 1)
            if not accepted:
                self.counters["rejected"] += 1
                self._last_reject_reason = reason

    def degraded_reason(self, now: float | None = None) -> str | None:
        """Why the data is doubted right now ("; "-joined), or None."""
        t = time.monotonic() if now is None else now
        with self._lock:
            reasons = list(self._degraded.values())
            if self._rejections is not None:
                rejected, total = self._rejections.counts(t)
                if total >= self._rejections.min_samples and rejected > self.reject_ratio * total:
                    reasons.append(
                        f"{rejected} of {total} in the last {self.reject_window:g} s rejected"
                        + (f" ({self._last_reject_reason})" if self._last_reject_reason else "")
                    )
        return "; ".join(reasons) if reasons else None

    # ---------------------------------------------------------------- views
    def age(self, now: float | None = None) -> float:
        """Seconds since the last update; inf if there never was one."""
        if self.last_update is None:
            return float("inf")
        return (time.monotonic() if now is None else now) - self.last_update

    def state(self, now: float | None = None) -> HealthState:
        if self.fault is not None:
            return HealthState.FAULT
        if self.last_update is None:
            return HealthState.DOWN
        if self.age(now) > self.stale_after:
            return HealthState.STALE
        if self.degraded_reason(now) is not None:
            return HealthState.DEGRADED
        return HealthState.OK

    def snapshot(self, now: float | None = None) -> dict[str, Any]:
        """JSON-ready view: state, age [s] (None if never updated), fault reason, degraded reason,
        counters."""
        age = self.age(now)
        degraded = self.degraded_reason(now)
        with self._lock:
            counters = dict(self.counters)
        return {
            "name": self.name,
            "state": self.state(now).value,
            "age_s": None if age == float("inf") else round(age, 4),
            "fault": self.fault,
            "degraded": degraded,
            "counters": counters,
        }
