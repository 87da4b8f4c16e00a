"""Scenario files: TOML describing the world, the start, the goal and the obstacles.

The format (every key) is documented in docs/simulator.md. Files are validated with pydantic; any
error is a ScenarioError whose message names the file, the bad field (e.g. `obstacles[2]
(circle).radius`) and what was expected. Numbers may be written as integers or decimals; strings
and booleans where a number belongs are errors. Frame: the world (map) frame, origin at the
lower-left corner of the field, x right, y up, yaw counter-clockwise; metres, seconds, radians.
"""

from __future__ import annotations

import math
import tomllib
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import shapely
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, ValidationError, model_validator

from firmware_sim.truth import TruthOverride

from .physics import PhysicsParams


class ScenarioError(ValueError):
    """A scenario that cannot be used; the message names the source, the field and the expectation."""


def _number(value: Any) -> Any:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"expected a number (integer or decimal), got {type(value).__name__} {value!r}")
    if not math.isfinite(float(value)):
        raise ValueError(f"expected a finite number, got {value!r}")
    return float(value)


Number = Annotated[float, BeforeValidator(_number)]
Point = tuple[Number, Number]


class _Model(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class WorldSpec(_Model):
    """The field [0, width] x [0, height] [m]; its border is a wall."""

    width: Annotated[Number, Field(gt=0)]
    height: Annotated[Number, Field(gt=0)]


class StartSpec(_Model):
    x: Number
    y: Number
    yaw: Number = 0.0


class GoalSpec(_Model):
    x: Number
    y: Number
    tolerance: Annotated[Number, Field(gt=0)] = 0.3
    yaw: Number | None = None


class _ObstacleBase(_Model):
    velocity: Point = (0.0, 0.0)
    bounce: tuple[Point, Point] | None = None
    height: Annotated[Number, Field(gt=0)] = 0.5

    @model_validator(mode="after")
    def _check_bounce(self) -> _ObstacleBase:
        if self.bounce is not None:
            (x0, y0), (x1, y1) = self.bounce
            if x1 < x0 or y1 < y0:
                raise ValueError(f"bounce must be [[xmin, ymin], [xmax, ymax]] with min <= max, got {self.bounce}")
            cx, cy = self.reference_point()
            if not (x0 <= cx <= x1 and y0 <= cy <= y1):
                raise ValueError(
                    f"bounce box {self.bounce} must contain the obstacle's centre ({cx:.3f}, {cy:.3f})"
                )
        return self

    def reference_point(self) -> tuple[float, float]:
        raise NotImplementedError


class CircleSpec(_ObstacleBase):
    shape: Literal["circle"]
    center: Point
    radius: Annotated[Number, Field(gt=0)]

    def reference_point(self) -> tuple[float, float]:
        return self.center


class SuperquadricSpec(_ObstacleBase):
    """|x'/h1|^(2m) + |y'/h2|^(2n) <= 1 in the frame rotated by yaw about center."""

    shape: Literal["superquadric"]
    center: Point
    semi_axes: tuple[Annotated[Number, Field(gt=0)], Annotated[Number, Field(gt=0)]]
    exponents: tuple[Annotated[Number, Field(ge=1)], Annotated[Number, Field(ge=1)]] = (1.0, 1.0)
    yaw: Number = 0.0

    def reference_point(self) -> tuple[float, float]:
        return self.center


class PolygonSpec(_ObstacleBase):
    """Any simple polygon (non-convex allowed); it moves with its area centroid."""

    shape: Literal["polygon"]
    vertices: Annotated[list[Point], Field(min_length=3)]

    @model_validator(mode="before")
    @classmethod
    def _check_simple(cls, data: Any) -> Any:
        if isinstance(data, dict) and isinstance(data.get("vertices"), list):
            try:
                poly = shapely.Polygon([tuple(float(c) for c in v) for v in data["vertices"]])
            except (TypeError, ValueError):
                return data  # the field validation names the bad vertex
            if not poly.is_valid or poly.area <= 0:
                raise ValueError(
                    "vertices must form a simple polygon with non-zero area (no self-intersections, "
                    f"no repeated points): {shapely.is_valid_reason(poly)}"
                )
        return data

    def reference_point(self) -> tuple[float, float]:
        c = shapely.Polygon(self.vertices).centroid
        return (c.x, c.y)


ObstacleSpec = Annotated[CircleSpec | SuperquadricSpec | PolygonSpec, Field(discriminator="shape")]


class Scenario(_Model):
    """One scenario. `expect` says whether the goal can be reached (the benchmark's targets use it)."""

    name: str
    description: str = ""
    world: WorldSpec
    start: StartSpec
    goal: GoalSpec
    time_limit: Annotated[Number, Field(gt=0)]
    obstacles: list[ObstacleSpec] = []
    expect: Literal["reachable", "unreachable"] = "reachable"
    polygon_cover_tolerance: Annotated[Number, Field(gt=0, le=0.5)] = 0.05
    physics: PhysicsParams = PhysicsParams()
    truth: TruthOverride = TruthOverride()

    @model_validator(mode="after")
    def _inside(self) -> Scenario:
        for label, (x, y) in (("start", (self.start.x, self.start.y)), ("goal", (self.goal.x, self.goal.y))):
            if not (0.0 < x < self.world.width and 0.0 < y < self.world.height):
                raise ValueError(
                    f"{label} ({x}, {y}) must lie inside the world (0, {self.world.width}) x (0, {self.world.height})"
                )
        return self


def _format_errors(source: str, err: ValidationError) -> str:
    lines = []
    for e in err.errors():
        parts: list[str] = []
        for item in e["loc"]:
            if isinstance(item, int):
                parts.append(f"[{item}]")
            elif item in ("circle", "superquadric", "polygon") and parts and parts[-1].endswith("]"):
                parts.append(f" ({item})")
            else:
                parts.append(("." if parts else "") + str(item))
        where = "".join(parts) or "(top level)"
        got = e.get("input")
        shown = "" if e["type"] in ("missing",) or isinstance(got, dict) else f" (got {got!r})"
        lines.append(f"{where}: {e['msg']}{shown}")
    return f"scenario {source}: " + "; ".join(lines)


def parse_scenario(data: dict[str, Any], source: str = "<dict>") -> Scenario:
    """Validate a decoded TOML table into a Scenario; ScenarioError names the bad field."""
    try:
        return Scenario.model_validate(data)
    except ValidationError as err:
        raise ScenarioError(_format_errors(source, err)) from err


def scenario_from_toml(text: str, source: str = "<string>") -> Scenario:
    """Parse TOML text into a Scenario."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"scenario {source}: not valid TOML: {err}") from err
    return parse_scenario(data, source)


def shipped_scenario_names() -> list[str]:
    """Names of the scenarios shipped in firmware_sim/scenarios, sorted."""
    folder = resources.files("firmware_sim") / "scenarios"
    return sorted(p.name[: -len(".toml")] for p in folder.iterdir() if p.name.endswith(".toml"))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A shipped scenario by name (e.g. "env1"), or a TOML file by path.

    Random fields are made by firmware_sim.world.random_field; `resolve_scenario` understands all three.
    """
    text_name = str(name_or_path)
    path = Path(text_name)
    if path.suffix != ".toml" and text_name in shipped_scenario_names():
        res = resources.files("firmware_sim") / "scenarios" / f"{text_name}.toml"
        return scenario_from_toml(res.read_text(encoding="utf-8"), f"'{text_name}'")
    if not path.is_file():
        raise ScenarioError(
            f"scenario {text_name!r}: no such file, and not a shipped scenario "
            f"(shipped: {', '.join(shipped_scenario_names())})"
        )
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise ScenarioError(f"scenario {text_name!r}: cannot read: {err}") from err
    return scenario_from_toml(text, f"'{path}'")
