"""Health of one driver: when it last heard from its device, what it dropped, whether it faulted.

Every driver owns one `Health` and updates it from its I/O path; the daemon reads snapshots for
the safety logic and the `health` telemetry. Times are `time.monotonic()` seconds.
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Literal

State = Literal["ok", "stale", "fault", "down"]


@dataclass
class Health:
    """name: component name; stale_after: seconds without an update before the data is stale."""

    name: str
    stale_after: float
    last_update: float | None = None
    fault: str | None = None
    counters: Counter[str] = field(default_factory=Counter)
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

    def age(self, now: float | None = None) -> float:
        """Seconds since the last update; inf if there never was one."""
        if self.last_update is None:
            return float("inf")
        return (time.monotonic() if now is None else now) - self.last_update

    def state(self, now: float | None = None) -> State:
        if self.fault is not None:
            return "fault"
        if self.last_update is None:
            return "down"
        return "stale" if self.age(now) > self.stale_after else "ok"

    def snapshot(self, now: float | None = None) -> dict[str, Any]:
        """JSON-ready view: state, age [s] (None if never updated), fault reason, counters."""
        age = self.age(now)
        with self._lock:
            counters = dict(self.counters)
        return {
            "name": self.name,
            "state": self.state(now),
            "age_s": None if age == float("inf") else round(age, 4),
            "fault": self.fault,
            "counters": counters,
        }
