"""Fault injection shared by the twins: a link that drops a fraction of what it carries and delays
the rest, on the twin's simulated clock. Generic over the item (CAN frames, serial chunks, ...).

Switchable at run time from another thread (tests, scenarios): every method takes the lock.
Deterministic for a given seed and sequence of calls.
"""

from __future__ import annotations

import heapq
import itertools
import random
import threading
from collections import Counter
from typing import Generic, TypeVar

T = TypeVar("T")


class LossyDelayLink(Generic[T]):
    """drop_fraction: probability in [0, 1] that an item is lost; delay: seconds an item waits
    before it is due. Times are the caller's clock [s] (the twin's simulated time)."""

    def __init__(self, *, drop_fraction: float = 0.0, delay: float = 0.0, seed: int = 0) -> None:
        self._lock = threading.Lock()
        self._rng = random.Random(seed)
        self._queue: list[tuple[float, int, T]] = []
        self._order = itertools.count()
        self._drop_fraction = 0.0
        self._delay = 0.0
        self.counters: Counter[str] = Counter()
        self.configure(drop_fraction=drop_fraction, delay=delay)

    def configure(self, *, drop_fraction: float | None = None, delay: float | None = None) -> None:
        """Change the impairment; None keeps a setting. Items already queued keep their due time."""
        if drop_fraction is not None and not 0.0 <= drop_fraction <= 1.0:
            raise ValueError(f"drop_fraction must be in [0, 1], got {drop_fraction}")
        if delay is not None and not delay >= 0.0:
            raise ValueError(f"delay must be >= 0 s, got {delay}")
        with self._lock:
            if drop_fraction is not None:
                self._drop_fraction = drop_fraction
            if delay is not None:
                self._delay = delay

    @property
    def drop_fraction(self) -> float:
        return self._drop_fraction

    @property
    def delay(self) -> float:
        return self._delay

    def push(self, item: T, now: float) -> bool:
        """Offer an item at time `now`; False if it was dropped."""
        with self._lock:
            if self._drop_fraction > 0.0 and self._rng.random() < self._drop_fraction:
                self.counters["dropped"] += 1
                return False
            if self._delay > 0.0:
                self.counters["delayed"] += 1
            heapq.heappush(self._queue, (now + self._delay, next(self._order), item))
            return True

    def pop_due(self, now: float) -> list[T]:
        """Items due at `now`, in due-time order (FIFO among equal times)."""
        due: list[T] = []
        with self._lock:
            while self._queue and self._queue[0][0] <= now:
                due.append(heapq.heappop(self._queue)[2])
            self.counters["passed"] += len(due)
        return due

    def clear(self) -> int:
        """Forget everything queued; returns how many items were discarded."""
        with self._lock:
            n = len(self._queue)
            self._queue.clear()
            return n

    def __len__(self) -> int:
        with self._lock:
            return len(self._queue)
