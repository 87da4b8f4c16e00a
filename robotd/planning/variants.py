"""The planner variants as configuration: what each name of `ControllerParams.planner` switches on.

One table instead of string branches in the controller and the local planner.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal


@dataclass(frozen=True)
class PlannerVariant:
    """objective: "paper" (pseudo distance along the global path) or "classic" (Fox et al.);
    global_path: whether a global plan is followed (else a straight line to the goal);
    refine: whether the local MPA refinement may run; mpa: the MPA variant of both stages;
    track: eq 14's tracking term on the chosen yaw rate."""

    objective: Literal["paper", "classic"]
    global_path: bool
    refine: bool
    mpa: Literal["original", "improved"]
    track: bool


VARIANTS: dict[str, PlannerVariant] = {
    "classic-dwa": PlannerVariant(objective="classic", global_path=False, refine=False, mpa="improved", track=False),
    "dwa-mpa": PlannerVariant(objective="paper", global_path=True, refine=True, mpa="original", track=True),
    "dwa-impa": PlannerVariant(objective="paper", global_path=True, refine=True, mpa="improved", track=True),
}


def variant(name: str) -> PlannerVariant:
    """The variant called `name`; ValueError naming the known ones otherwise."""
    try:
        return VARIANTS[name]
    except KeyError:
        raise ValueError(f"unknown planner {name!r} (known: {', '.join(VARIANTS)})") from None
