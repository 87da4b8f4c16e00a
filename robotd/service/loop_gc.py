"""The garbage collector kept out of the control cycle, and a short GIL switch interval (issue 11,
the daemon's tail).

CPython's cyclic collector runs whenever an allocation count crosses a threshold, in whichever
thread allocates, so a full collection of the daemon's heap (zenoh, numpy, pydantic, the twin)
could land inside a controller step. `LoopGc` instead

- after start-up collects once and moves every surviving object to the permanent generation
  (`gc.freeze`): later collections do not traverse the start-up heap;
- disables the automatic collector while the loop runs;
- collects explicitly in the slack after a cycle's write: the young generation after every
  cycle, generation 1 every `MIDDLE_EVERY` cycles and everything every `FULL_EVERY` cycles, and
  only when at least `min_slack` [s] remain before the next cycle is due (a late loop skips it;
  the skipped generation is collected at the next cycle with slack, or after `MAX_SKIPS`
  skips in a row regardless, so garbage never piles up on a loop that stays late).

`start` also shortens the interpreter's thread switch interval to `SWITCH_INTERVAL` [s] while
the loop runs (Python's default is 5 ms). Every time the loop's thread gives up the GIL, in a
numpy call on a large array or in I/O, another thread (the in-process twin's camera renderer,
the camera detector) may take it, and the loop then waits up to one switch interval to get it
back; a step makes dozens of such calls. `close` restores the previous interval.

Reference counting still frees everything acyclic at once; only reference cycles wait for the
next explicit collection (at most a few cycles). `close` re-enables the automatic collector.
"""

from __future__ import annotations

import gc
import sys
import time

MIDDLE_EVERY = 10
FULL_EVERY = 100
MAX_SKIPS = 20
SWITCH_INTERVAL = 0.0005  # s


class LoopGc:
    """Explicit collections between control cycles; `min_slack` [s] is the time a collection
    needs at least before the next cycle is due."""

    def __init__(self, min_slack: float = 0.02) -> None:
        self.min_slack = min_slack
        self.enabled_before = gc.isenabled()
        self.switch_interval_before = sys.getswitchinterval()
        self.collections = 0
        self.skipped = 0
        self.collect_s = 0.0
        self.max_collect_s = 0.0
        self._cycles = 0
        self._owed = 0
        self._skips = 0

    def start(self) -> None:
        """Collect the start-up garbage, freeze the survivors, stop automatic collections; the
        short switch interval."""
        gc.collect()
        gc.freeze()
        gc.disable()
        sys.setswitchinterval(SWITCH_INTERVAL)

    def after_cycle(self, slack: float) -> None:
        """Collect what is due, if `slack` [s] (time left before the next cycle) allows."""
        self._cycles += 1
        due = 2 if self._cycles % FULL_EVERY == 0 else 1 if self._cycles % MIDDLE_EVERY == 0 else 0
        generation = max(due, self._owed)
        if slack < self.min_slack and self._skips < MAX_SKIPS:
            self.skipped += 1
            self._skips += 1
            self._owed = generation
            return
        t0 = time.perf_counter()
        gc.collect(generation)
        took = time.perf_counter() - t0
        self._owed = 0
        self._skips = 0
        self.collections += 1
        self.collect_s += took
        self.max_collect_s = max(self.max_collect_s, took)

    def close(self) -> None:
        """Back to automatic collections (if they were on before `start`) and the previous switch
        interval."""
        sys.setswitchinterval(self.switch_interval_before)
        gc.unfreeze()
        if self.enabled_before:
            gc.enable()
