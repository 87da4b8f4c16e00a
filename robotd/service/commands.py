"""Validation of operator commands: parse, check, and turn into what the daemon acts on.

A command arrives as the JSON payload of a zenoh query on ``robot/<id>/cmd/<name>``. Nothing
from the network reaches the daemon unchecked: the payload must be a JSON object of the
command's model (``messages.COMMANDS``), every number finite, no unknown fields, and a goal must lie
inside the configured workspace. A bad command is never an exception: ``validate_command``
returns a rejected ``Decision`` whose reason names the field and what was expected.

``stop`` and ``estop`` are the exception: they act on the key alone, like a safety device. Whatever
their body (empty, garbage, non-UTF-8, wrong types, too large) they are always an
``OperatorCommand``; a body that does not validate only sets ``malformed`` (what was wrong), which
the daemon reports in the reply and in an event. Their ``reason`` is used when it is readable.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from robotd.planning.types import Goal

from .messages import COMMANDS, CommandReply, GoalCommand, GoalInfo, JogCommand, now_ns

#: Largest command payload accepted [bytes]; a goal is well under 200.
MAX_PAYLOAD_BYTES = 4096


class Workspace(BaseModel):
    """The rectangle goals must lie in [m] (odom frame), shrunk by ``margin`` on every side."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    x_min: float = Field(description="lowest goal x [m] (odom frame)")
    x_max: float = Field(description="highest goal x [m]")
    y_min: float = Field(description="lowest goal y [m]")
    y_max: float = Field(description="highest goal y [m]")
    margin: float = Field(0.0, ge=0, description="goals must be at least this far inside the border [m]")

    @model_validator(mode="after")
    def _check(self) -> Workspace:
        if not (self.x_max - self.x_min > 2 * self.margin and self.y_max - self.y_min > 2 * self.margin):
            raise ValueError(
                f"workspace is empty: x [{self.x_min}, {self.x_max}], y [{self.y_min}, {self.y_max}],"
                f" margin {self.margin}"
            )
        return self

    def contains(self, x: float, y: float) -> bool:
        m = self.margin
        return self.x_min + m <= x <= self.x_max - m and self.y_min + m <= y <= self.y_max - m

    def describe(self) -> str:
        m = self.margin
        return f"x in [{self.x_min + m:g}, {self.x_max - m:g}] m, y in [{self.y_min + m:g}, {self.y_max - m:g}] m"


class GoalPolicy(BaseModel):
    """Where goals may be and what tolerance they get."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    workspace: Workspace = Field(description="the rectangle goals must lie in")
    default_tolerance: float = Field(0.3, gt=0, description="arrival radius when a goal gives none [m]")
    min_tolerance: float = Field(0.05, gt=0, description="smallest arrival radius accepted [m]")
    max_tolerance: float = Field(5.0, gt=0, description="largest arrival radius accepted [m]")

    @model_validator(mode="after")
    def _check(self) -> GoalPolicy:
        if not self.min_tolerance <= self.default_tolerance <= self.max_tolerance:
            raise ValueError(
                f"default_tolerance {self.default_tolerance} must lie in"
                f" [min_tolerance {self.min_tolerance}, max_tolerance {self.max_tolerance}]"
            )
        return self


@dataclass(frozen=True)
class OperatorCommand:
    """A validated command. name: goal | stop | resume | estop; goal set only for ``goal``.

    note: the operator's reason; malformed: for stop / estop, why the body did not validate
    ("" when it did): the command still acts.
    """

    name: str
    goal: Goal | None = None
    note: str = ""
    malformed: str = ""
    jog: tuple[float, float, float] | None = None  # cmd/jog: v [m/s], omega [rad/s], hold [s] (jog.py)



#: Commands that act on the key alone: a bad body is reported, never a reason to refuse.
SAFETY_COMMANDS = frozenset({"stop", "estop"})


@dataclass(frozen=True)
class Decision:
    """The daemon's answer to a command."""

    accepted: bool
    reason: str = ""

    @classmethod
    def accept(cls, reason: str = "") -> Decision:
        return cls(True, reason)

    @classmethod
    def reject(cls, reason: str) -> Decision:
        return cls(False, reason)


def _describe_errors(exc: ValidationError) -> str:
    """One line naming each bad field and what was expected."""
    parts = []
    for err in exc.errors(include_url=False):
        loc = ".".join(str(p) for p in err["loc"])
        kind = err["type"]
        if kind == "json_invalid":
            parts.append(f"malformed JSON ({err['msg'].removeprefix('Invalid JSON: ')})")
        elif kind in ("model_type", "model_attributes_type", "dict_type"):
            parts.append("payload must be a JSON object")
        elif kind == "missing":
            parts.append(f"missing field '{loc}'")
        elif kind == "extra_forbidden":
            parts.append(f"unknown field '{loc}'")
        elif kind == "finite_number":
            parts.append(f"'{loc}' must be a finite number")
        else:
            parts.append(f"'{loc}': {err['msg'][0].lower()}{err['msg'][1:]}")
    return "; ".join(parts)


def parse_command(name: str, payload: bytes | str | None) -> BaseModel | Decision:
    """The command's model from its JSON payload, or a rejected Decision saying why."""
    model = COMMANDS.get(name)
    if model is None:
        return Decision.reject(f"unknown command '{name[:64]}' (known: {', '.join(COMMANDS)})")
    raw = payload.encode() if isinstance(payload, str) else (payload or b"")
    if len(raw) > MAX_PAYLOAD_BYTES:
        return Decision.reject(f"payload too large ({len(raw)} bytes > {MAX_PAYLOAD_BYTES})")
    if not raw.strip():
        if model is GoalCommand:
            return Decision.reject("missing payload: expected a JSON object with x and y [m]")
        raw = b"{}"
    try:
        return model.model_validate_json(raw)
    except ValidationError as exc:
        return Decision.reject(_describe_errors(exc))


def _safety_command(name: str, payload: bytes | str | None) -> OperatorCommand:
    """stop / estop from any body: the reason if one can be read, and what was malformed."""
    parsed = parse_command(name, payload)
    if not isinstance(parsed, Decision):
        return OperatorCommand(name, note=getattr(parsed, "reason", ""))
    note = ""
    raw = payload.encode(errors="replace") if isinstance(payload, str) else (payload or b"")
    if len(raw) <= MAX_PAYLOAD_BYTES:  # salvage a readable reason from a body with other faults
        try:
            data = json.loads(raw)
        except (ValueError, RecursionError):
            data = None
        if isinstance(data, dict) and isinstance(data.get("reason"), str):
            note = "".join(c for c in data["reason"][:200] if c.isprintable())
    return OperatorCommand(name, note=note, malformed=f"body malformed ({parsed.reason[:300]}); ignored")


def validate_command(name: str, payload: bytes | str | None, policy: GoalPolicy) -> OperatorCommand | Decision:
    """Parse and check one command; an ``OperatorCommand`` for the daemon or a rejected ``Decision``.

    stop and estop always give an ``OperatorCommand`` (``malformed`` says what was wrong)."""
    if name in SAFETY_COMMANDS:
        return _safety_command(name, payload)
    parsed = parse_command(name, payload)
    if isinstance(parsed, Decision):
        return parsed
    if isinstance(parsed, GoalCommand):
        if not policy.workspace.contains(parsed.x, parsed.y):
            return Decision.reject(
                f"goal ({parsed.x:g}, {parsed.y:g}) is outside the workspace ({policy.workspace.describe()})"
            )
        tolerance = policy.default_tolerance if parsed.tolerance is None else parsed.tolerance
        if not policy.min_tolerance <= tolerance <= policy.max_tolerance:
            return Decision.reject(
                f"'tolerance' must lie in [{policy.min_tolerance:g}, {policy.max_tolerance:g}] m, got {tolerance:g}"
            )
        yaw = None if parsed.yaw is None else math.remainder(parsed.yaw, math.tau)
        return OperatorCommand(name, goal=Goal(parsed.x, parsed.y, yaw, tolerance))
    if isinstance(parsed, JogCommand):
        return OperatorCommand(name, jog=(parsed.v, parsed.omega, parsed.hold))
    return OperatorCommand(name, note=getattr(parsed, "reason", ""))


def make_reply(robot_id: str, name: str, decision: Decision, command: OperatorCommand | None = None) -> CommandReply:
    """The ``CommandReply`` for a decision (with the goal as it will be driven, when accepted)."""
    goal = None
    if decision.accepted and command is not None and command.goal is not None:
        g = command.goal
        goal = GoalInfo(x=g.x, y=g.y, yaw=g.yaw, tolerance=g.tolerance)
    return CommandReply(
        robot_id=robot_id,
        stamp_ns=now_ns(),
        command=name[:64],
        status="accepted" if decision.accepted else "rejected",
        reason=decision.reason or ("ok" if decision.accepted else "rejected"),
        goal=goal,
    )
