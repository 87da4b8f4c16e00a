"""The run summary robotd prints at exit (and `--until-goal`'s verdict).

Outcomes and the exit status of `robotd --until-goal` (see robotd.service.main):

============  ===  =====================================================================
outcome       exit  meaning
============  ===  =====================================================================
reached        0   the controller reported the goal reached
stopped        0   stopped by SIGTERM/SIGINT without --until-goal (a normal service stop)
interrupted    6   stopped by a signal before the goal (--until-goal)
unreachable    3   the controller found no collision-free path
collision      4   the simulator reported a contact of the footprint (sim only)
timeout        5   no verdict within the time limit (--until-goal)
============  ===  =====================================================================
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from typing import Any

from .modes import Outcome

EXIT_CODES = {Outcome.REACHED: 0, Outcome.STOPPED: 0, Outcome.INTERRUPTED: 6, Outcome.UNREACHABLE: 3,
              Outcome.COLLISION: 4, Outcome.TIMEOUT: 5}


@dataclass
class RunSummary:
    """What a run did. Times [s], lengths [m], step/cycle times [ms]; None: not known."""

    outcome: Outcome = Outcome.STOPPED
    reason: str = ""
    run_time_s: float = 0.0
    time_to_goal_s: float | None = None
    path_length_m: float = 0.0
    path_length_source: str = "odometry"
    min_clearance_m: float | None = None
    final_goal_distance_m: float | None = None
    final_goal_distance_source: str = "odometry"
    collided: bool | None = None
    cycles: int = 0
    step_ms_p50: float | None = None
    step_ms_p99: float | None = None
    step_ms_max: float | None = None
    step_ms_p99_without_adoption: float | None = None  # the cycles that adopted no new global plan
    adopting_cycles: int = 0
    cycle_ms_p50: float | None = None
    cycle_ms_p99: float | None = None
    cycle_ms_max: float | None = None
    overruns: int = 0
    deadline_misses: int = 0
    skipped_slots: int = 0
    telemetry: dict[str, int] = field(default_factory=dict)

    @property
    def exit_code(self) -> int:
        return EXIT_CODES.get(Outcome(self.outcome), 1)

    def as_dict(self) -> dict[str, Any]:
        out = asdict(self)
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in out.items()}

    def to_json(self) -> str:
        return json.dumps(self.as_dict(), sort_keys=True)

    def to_text(self) -> str:
        """Human-readable lines, one fact each."""

        def f(v: float | None, unit: str, digits: int = 2) -> str:
            return "n/a" if v is None or not math.isfinite(v) else f"{v:.{digits}f} {unit}"

        lines = [
            f"outcome:            {self.outcome}" + (f" ({self.reason})" if self.reason else ""),
            f"time to goal:       {f(self.time_to_goal_s, 's', 1)}",
            f"path length:        {f(self.path_length_m, 'm')} ({self.path_length_source})",
            f"min clearance:      {f(self.min_clearance_m, 'm', 3)}" + ("" if self.min_clearance_m is None else " (simulator truth)"),
            f"final goal dist.:   {f(self.final_goal_distance_m, 'm', 3)} ({self.final_goal_distance_source})",
        ]
        if self.collided is not None:
            lines.append(f"collision:          {'yes' if self.collided else 'no'}")
        lines += [
            f"control cycles:     {self.cycles} in {self.run_time_s:.1f} s",
            f"step time:          p50 {f(self.step_ms_p50, 'ms')}, p99 {f(self.step_ms_p99, 'ms')}, max {f(self.step_ms_max, 'ms')}",
            f"step, no adoption:  p99 {f(self.step_ms_p99_without_adoption, 'ms')} ({self.adopting_cycles} cycles adopted a plan)",
            f"cycle time:         p50 {f(self.cycle_ms_p50, 'ms')}, p99 {f(self.cycle_ms_p99, 'ms')}, max {f(self.cycle_ms_max, 'ms')}",
            f"overruns:           {self.overruns} (cycles longer than the period)",
            f"deadline misses:    {self.deadline_misses} (cycles ending after their deadline)",
            f"skipped slots:      {self.skipped_slots}",
        ]
        return "\n".join(lines)
