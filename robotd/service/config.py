"""The daemon's whole configuration: one TOML file, validated before anything touches hardware.

Sections (each a pydantic model with ``extra="forbid"``, so a typo is an error naming the key):

=================  ==========================================================================
key / section      model
=================  ==========================================================================
``robot_id``       the ``robot/<robot_id>/`` zenoh prefix (also ``zenoh.robot_id``)
``initial_pose``   where the odom frame starts, in the map frame (REP-105): map = odom
``workspace``      the rectangle goals and the global planner live in (map frame)
``goal_policy``    goal tolerances accepted from operators
``goal``           optional goal driven to after start-up
``planning``       ``robotd.planning.params.ControllerParams``
``motors``         ``hal.motors.MotorsConfig``
``ultrasonic``     ``hal.ultrasonic.UltrasonicConfig``
``camera``         ``hal.camera.CameraConfig`` + ``enabled`` + ``[camera.model]`` (pinhole, mount)
``perception``     ``PerceptionParams`` + ``[perception.camera]`` (camera floor detection)
``zenoh``          ``robotd.service.zenoh_config.ZenohConfig``
``safety``         stale-sensor and motor-fault policies
``control``        loop rate, deadline, motor arming policy
``telemetry``      publication rates
``sim``            run the firmware twin in-process instead of hardware
``recording``      rotating MCAP recordings (``export_config``); ``foxglove``, ``ros2``: live exports
=================  ==========================================================================

`load_config(path)` returns a resolved `DaemonConfig` or raises `ConfigError` with one line that
names the key, the value and what was expected. Resolution fills what follows from other keys:
with ``sim.enabled`` the scenario gives the default initial pose, workspace and goal;
``planning.workspace`` comes from ``workspace`` and ``planning.control_period`` from
``control.rate_hz``; ``zenoh.robot_id`` from ``robot_id``. Setting one of those twice with
different values is an error, never a silent override. Units: SI (m, s, rad), REP-103 axes.
"""

from __future__ import annotations

import json
import math
import re
import tomllib
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator
from pydantic_core import ErrorDetails

from hal.camera.config import CameraConfig
from hal.motors.config import MotorsConfig
from hal.ultrasonic.config import UltrasonicConfig
from robotd.description import CameraModelParams
from robotd.perception.camera_obstacles import CameraPerceptionParams
from robotd.perception.pipeline import PerceptionParams
from robotd.planning.params import ControllerParams

from .commands import GoalPolicy, Workspace
from .export_config import FoxgloveConfig, RecordingConfig, Ros2Config
from .messages import ROBOT_ID_PATTERN
from .sim_host import ScenarioInfo, check_fault, load_scenario
from .zenoh_config import ZenohConfig


class ConfigError(ValueError):
    """A configuration that cannot be used; the message is one line naming key, value, expectation."""


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class PoseConfig(_Section):
    """A pose of base_link in the map frame: x, y [m], yaw [rad] counter-clockwise from +x."""

    x: float = Field(0.0, description="x [m]")
    y: float = Field(0.0, description="y [m]")
    yaw: float = Field(0.0, ge=-math.pi, le=math.pi, description="yaw [rad], in [-pi, pi]")


class GoalConfig(_Section):
    """A goal driven to after start-up, checked like an operator's cmd/goal."""

    x: float = Field(description="goal x [m] (map = odom frame)")
    y: float = Field(description="goal y [m]")
    yaw: float | None = Field(None, ge=-math.pi, le=math.pi, description="final heading [rad]; unset: any")
    tolerance: float | None = Field(None, gt=0, description="arrival radius [m]; unset: goal_policy.default_tolerance")


class GoalLimits(_Section):
    """Tolerances of goals (the rest of `GoalPolicy`; its workspace is the top-level one)."""

    default_tolerance: float = Field(0.3, gt=0, description="arrival radius when a goal gives none [m]")
    min_tolerance: float = Field(0.05, gt=0, description="smallest arrival radius accepted [m]")
    max_tolerance: float = Field(5.0, gt=0, description="largest arrival radius accepted [m]")


class StalePolicy(_Section):
    """What a sensor kind's stale data does to the robot."""

    max_age: float = Field(gt=0, le=60, description="data older than this is stale [s]")
    action: Literal["slow", "stop"] = Field(description="slow: cap the wheel speeds at speed_cap; stop: brake to zero")
    speed_cap: float = Field(0.15, ge=0, le=20, description="wheel rim speed cap while stale with action slow [m/s]")


class MotorFaultPolicy(_Section):
    """What heartbeat loss or an axis error does: the robot always stops; then recover or latch."""

    action: Literal["recover", "latch"] = Field(
        "recover", description="recover: re-arm when the fault clears; latch: stay stopped until cmd/resume"
    )
    recovery_delay: float = Field(1.0, ge=0, le=600, description="the fault must be gone this long before re-arming [s]")
    retry_interval: float = Field(2.0, gt=0, le=600, description="wait between failed re-arm attempts [s]")
    max_attempts: int = Field(0, ge=0, le=10_000, description="failed re-arm attempts before latching; 0: no limit")


class SafetyConfig(_Section):
    """The daemon's [safety] section."""

    ultrasonic: StalePolicy = StalePolicy(max_age=0.5, action="slow", speed_cap=0.15)
    camera: StalePolicy = StalePolicy(max_age=1.0, action="slow", speed_cap=0.25)
    encoders: StalePolicy = StalePolicy(max_age=0.3, action="stop", speed_cap=0.0)
    motor_fault: MotorFaultPolicy = MotorFaultPolicy()
    state_dir: str | None = Field(
        None, min_length=1, max_length=4096,
        description="where the e-stop latch and the run marker persist; unset: $STATE_DIRECTORY (systemd"
        " StateDirectory=), else $XDG_STATE_HOME/robotd, else ~/.local/state/robotd",
    )
    after_unclean_exit: Literal["disarmed", "continue"] = Field(
        "disarmed",
        description="after a previous run that did not stop cleanly (crash, SIGKILL, watchdog restart): disarmed:"
        " come up idle, the configured goal and activate=at_start not applied until cmd/goal or cmd/resume;"
        " continue: start as usual. A persisted e-stop always holds, whatever this says",
    )


class ControlConfig(_Section):
    """The control loop: rate, deadline, when the motors are armed."""

    rate_hz: float = Field(10.0, ge=0.1, le=100, description="control rate [Hz]; sets planning.control_period")
    deadline: float | None = Field(
        None, gt=0, description="a cycle must end this long after its scheduled start [s]; unset: one period"
    )
    max_lateness: float = Field(
        0.5, ge=0, le=10, description="a cycle later than this many periods is skipped (counted), not run"
    )
    activate: Literal["on_goal", "at_start"] = Field(
        "on_goal", description="arm the motors when a goal arrives, or right after start-up"
    )
    disarm_when_idle: bool = Field(True, description="set the axes IDLE when there is nothing to drive and the wheels stand")
    sensor_startup_timeout: float = Field(
        2.0, ge=0, le=120, description="before READY, wait this long for first data from every sensor [s] (not fatal)"
    )
    shutdown_timeout: float = Field(0.6, gt=0, le=30, description="how long stopping may wait for the axes to go IDLE [s]")
    max_failed_cycles: int = Field(
        10, ge=1, le=10_000,
        description="after this many consecutive failed cycles (an exception) robotd stops the wheels and exits"
        " with status 7 so that systemd restarts it",
    )
    planner_worker: Literal["process", "thread"] = Field(
        "process", description="where global plans run: a worker process (no GIL shared with the loop) or a thread"
    )

    @property
    def period(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def deadline_s(self) -> float:
        return self.deadline if self.deadline is not None else self.period


class TelemetryConfig(_Section):
    """How often each topic is published (state goes out every cycle)."""

    obstacles_every: int = Field(2, ge=1, le=100_000, description="publish obstacles every N cycles")
    plan_every: int = Field(5, ge=1, le=100_000, description="publish the plan every N cycles (and whenever it was re-planned)")
    ultrasonic_every: int = Field(1, ge=1, le=100_000, description="publish sensors/ultrasonic every N cycles")
    health_period: float = Field(1.0, gt=0, le=3600, description="publish health this often [s] (and on every state change)")
    status_period: float = Field(5.0, gt=0, le=3600, description="refresh the systemd STATUS= line this often [s]")


class SimConfig(_Section):
    """Run the firmware twin (SimRig) in-process: drivers point at its bus, ptys and stream."""

    enabled: bool = Field(False, description="run the simulated robot instead of hardware")
    scenario: str = Field("env1", min_length=1, description="shipped scenario name or a scenario TOML path")
    seed: int = Field(0, ge=0, le=2**32 - 1, description="seed of the simulator's noise and disturbances")
    use_scenario_goal: bool = Field(True, description="without [goal], drive to the scenario's goal")
    camera_fps: float = Field(8.0, gt=0, le=30, description="frames the twin renders per second")
    tick_period: float = Field(0.01, gt=0, le=0.05, description="the twin's clock tick (steps the World) [s]")
    faults: list[str] = Field(
        default_factory=list, max_length=64, description="timed faults, KIND[:TARGET][=VALUE][@START[-END]] (firmware-sim --fault)"
    )
    time_limit: float | None = Field(
        None, gt=0, description="--until-goal gives up after this long [s]; unset: the scenario's time_limit"
    )

    @field_validator("faults")
    @classmethod
    def _faults(cls, specs: list[str]) -> list[str]:
        for i, text in enumerate(specs):
            try:
                check_fault(text)
            except ValueError as exc:
                raise ValueError(f"item {i}: {exc}") from None
        return specs


class CameraSection(CameraConfig):
    """[camera]: the driver's CameraConfig, whether the camera is used, and its pinhole model."""

    enabled: bool = Field(True, description="use the camera (false: ultrasonic only)")
    model: CameraModelParams = Field(default_factory=CameraModelParams, description="image size, field of view, mount")

    def driver_config(self, source: int | str | None = None) -> CameraConfig:
        """The hal CameraConfig part (optionally with another source)."""
        values = self.model_dump(exclude={"enabled", "model"})
        if source is not None:
            values["source"] = source
        return CameraConfig.model_validate(values)


class PerceptionSection(PerceptionParams):
    """[perception]: the pipeline's PerceptionParams plus [perception.camera] (floor detection)."""

    camera: CameraPerceptionParams = Field(default_factory=CameraPerceptionParams)

    def pipeline_params(self) -> PerceptionParams:
        return PerceptionParams.model_validate(self.model_dump(exclude={"camera"}))


_DERIVED_PLANNING = ("workspace", "control_period")
SHIPPED_PERIOD = 0.1  # [s]: control.rate_hz's default, for which the tracker's clocks are set
TRACKER_CLOCKS = ("max_age", "tentative_max_age")  # counted in cycles of the shipped rate


def _tracker_clocks_for(perception: PerceptionSection, period: float) -> PerceptionSection:
    """The tracker's memory in control cycles: at a slower rate than the shipped 10 Hz, each of
    `TRACKER_CLOCKS` not set explicitly grows by period / SHIPPED_PERIOD. At 1.25 s a tentative
    track would otherwise be dropped before the next cycle could confirm it (1 s), and an
    obstacle out of the sonars' cones forgotten after 8 cycles (10 s) while a slow robot is still
    going round it (the HIL collisions r17 and r30, docs/hil.md)."""
    scale = period / SHIPPED_PERIOD
    tracker = perception.tracker
    unset = [k for k in TRACKER_CLOCKS if k not in tracker.model_fields_set]
    if scale <= 1.0 or not unset:
        return perception
    scaled = tracker.model_copy(update={k: getattr(tracker, k) * scale for k in unset})
    return perception.model_copy(update={"tracker": scaled})


class DaemonConfig(_Section):
    """Everything robotd reads at start-up. Use `load_config` (or `parse_config`) to build one."""

    robot_id: str = Field("robot1", pattern=ROBOT_ID_PATTERN, description="key prefix robot/<robot_id>/")
    initial_pose: PoseConfig | None = Field(None, description="odom origin in the map frame; sim: the scenario start")
    workspace: Workspace | None = Field(None, description="goal and planner bounds; sim: the scenario's field")
    goal_policy: GoalLimits = GoalLimits()
    goal: GoalConfig | None = None
    planning: ControllerParams = ControllerParams()
    motors: MotorsConfig = MotorsConfig()
    ultrasonic: UltrasonicConfig = UltrasonicConfig()
    camera: CameraSection = CameraSection()
    perception: PerceptionSection = PerceptionSection()
    zenoh: ZenohConfig = ZenohConfig()
    safety: SafetyConfig = SafetyConfig()
    control: ControlConfig = ControlConfig()
    telemetry: TelemetryConfig = TelemetryConfig()
    sim: SimConfig = SimConfig()
    recording: RecordingConfig = RecordingConfig()  # export_config: [recording], [foxglove], [ros2]
    foxglove: FoxgloveConfig = FoxgloveConfig()
    ros2: Ros2Config = Ros2Config()

    @model_validator(mode="after")
    def _resolve(self) -> DaemonConfig:
        scenario = load_sim_scenario(self.sim) if self.sim.enabled else None
        updates: dict[str, Any] = {}

        # initial pose and workspace: explicit, or the scenario's in simulation
        pose = self.initial_pose
        if scenario is not None:
            start = PoseConfig(x=scenario.start[0], y=scenario.start[1], yaw=math.remainder(scenario.start[2], math.tau))
            if pose is not None and not _same_pose(pose, start):
                raise ValueError(
                    f"initial_pose = {_pose_text(pose)}: differs from the start of sim scenario "
                    f"{self.sim.scenario!r} {_pose_text(start)}; remove initial_pose or make them equal"
                )
            pose = start
        updates["initial_pose"] = pose or PoseConfig()
        workspace = self.workspace
        if workspace is None:
            if scenario is None:
                raise ValueError("workspace: missing; expected a table {x_min, x_max, y_min, y_max} [m] (map frame)")
            workspace = Workspace(x_min=0.0, x_max=scenario.width, y_min=0.0, y_max=scenario.height, margin=0.5)
        updates["workspace"] = workspace
        p0 = updates["initial_pose"]
        if not (workspace.x_min <= p0.x <= workspace.x_max and workspace.y_min <= p0.y <= workspace.y_max):
            raise ValueError(f"initial_pose = {_pose_text(p0)}: expected a position inside the workspace")

        # planning: workspace and period follow from the top-level keys
        ws_tuple = (workspace.x_min, workspace.y_min, workspace.x_max, workspace.y_max)
        period = self.control.period
        explicit = self.planning.model_fields_set
        if "workspace" in explicit and tuple(self.planning.workspace) != ws_tuple:
            raise ValueError(
                f"planning.workspace = {list(self.planning.workspace)}: set by the top-level [workspace]; remove it"
            )
        if "control_period" in explicit and not math.isclose(self.planning.control_period, period):
            raise ValueError(
                f"planning.control_period = {self.planning.control_period}: expected 1 / control.rate_hz = {period:g} s;"
                " set control.rate_hz instead"
            )
        dwa = self.planning.dwa  # eq 9's window is one control period unless set on its own
        if "window_time" not in dwa.model_fields_set:
            dwa = dwa.model_copy(update={"window_time": period})
        updates["planning"] = self.planning.model_copy(
            update={"workspace": ws_tuple, "control_period": period, "dwa": dwa}
        )
        _check_sizes(updates["planning"])
        updates["perception"] = _tracker_clocks_for(self.perception, period)

        # one robot: the motors' wheel radius is the planner's
        r_motor, r_plan = self.motors.transmission.wheel_radius, self.planning.robot.wheel_radius
        if not math.isclose(r_motor, r_plan):
            raise ValueError(
                f"motors.transmission.wheel_radius = {r_motor}: expected planning.robot.wheel_radius = {r_plan}"
                " (one robot, one wheel radius)"
            )

        # zenoh key prefix
        if "robot_id" in self.zenoh.model_fields_set and self.zenoh.robot_id != self.robot_id:
            raise ValueError(f"zenoh.robot_id = {self.zenoh.robot_id!r}: expected robot_id = {self.robot_id!r} (or leave it out)")
        updates["zenoh"] = self.zenoh.model_copy(update={"robot_id": self.robot_id})
        allowed, why = self.zenoh.command_security(self.sim.enabled)
        if not allowed:
            raise ValueError(why)

        limits = self.goal_policy
        if not limits.min_tolerance <= limits.default_tolerance <= limits.max_tolerance:
            raise ValueError(
                f"goal_policy.default_tolerance = {limits.default_tolerance}: expected a value in "
                f"[min_tolerance {limits.min_tolerance}, max_tolerance {limits.max_tolerance}]"
            )

        # the initial goal: as given, or the scenario's
        goal = self.goal
        if goal is None and scenario is not None and self.sim.use_scenario_goal:
            (gx, gy), gyaw = scenario.goal, scenario.goal_yaw
            goal = GoalConfig(x=gx, y=gy, yaw=None if gyaw is None else math.remainder(gyaw, math.tau),
                              tolerance=scenario.goal_tolerance)
        if goal is not None:
            if not workspace.contains(goal.x, goal.y):
                raise ValueError(f"goal = ({goal.x:g}, {goal.y:g}): expected a point inside the workspace ({workspace.describe()})")
            tol = limits.default_tolerance if goal.tolerance is None else goal.tolerance
            if not limits.min_tolerance <= tol <= limits.max_tolerance:
                raise ValueError(
                    f"goal.tolerance = {tol:g}: expected a value in [{limits.min_tolerance:g}, {limits.max_tolerance:g}] m"
                    " (goal_policy)"
                )
            goal = goal.model_copy(update={"tolerance": tol})
        updates["goal"] = goal

        for key, value in updates.items():
            object.__setattr__(self, key, value)
        return self

    # ------------------------------------------------------------------ derived views
    @property
    def goal_policy_model(self) -> GoalPolicy:
        """The GoalPolicy the command server validates goals with."""
        assert self.workspace is not None
        return GoalPolicy(workspace=self.workspace, **self.goal_policy.model_dump())

    @property
    def initial_pose_tuple(self) -> tuple[float, float, float]:
        assert self.initial_pose is not None
        return (self.initial_pose.x, self.initial_pose.y, self.initial_pose.yaw)


#: Sizes implied by several keys together, bounded so that no configuration exhausts CPU or memory.
MAX_DWA_CANDIDATES = 20_000  # (v_max - v_min) / v_resolution x 2 omega_max / omega_resolution
MAX_ROLLOUT_STEPS = 400  # dwa.horizon / dwa.rollout_dt (and stop_horizon / rollout_dt)
MAX_GRID_CELLS = 4_000_000  # workspace area / global_planner.grid_resolution^2
MAX_LOCAL_EVALUATIONS = 20_000  # local.mpa.population x local.mpa.iterations, every cycle


def _check_sizes(planning: ControllerParams) -> None:
    """ValueError naming the keys when the sizes they imply are beyond the bounds above."""
    r, d, g = planning.robot, planning.dwa, planning.global_planner
    n_v = (r.v_max - r.v_min) / d.v_resolution + 1  # floats: huge ratios compare, never overflow
    n_w = 2 * r.omega_max / d.omega_resolution + 1
    if n_v * n_w > MAX_DWA_CANDIDATES:
        raise ValueError(
            f"planning.dwa.v_resolution = {d.v_resolution:g}, omega_resolution = {d.omega_resolution:g}: {n_v:.0f} x {n_w:.0f}"
            f" speed samples; expected at most {MAX_DWA_CANDIDATES} candidates (coarser resolutions)"
        )
    for name, horizon in (("horizon", d.horizon), ("stop_horizon", d.stop_horizon)):
        if horizon / d.rollout_dt > MAX_ROLLOUT_STEPS:
            raise ValueError(
                f"planning.dwa.{name} = {horizon:g}, rollout_dt = {d.rollout_dt:g}: {horizon / d.rollout_dt:.0f} rollout"
                f" steps; expected at most {MAX_ROLLOUT_STEPS} (a larger rollout_dt or a shorter {name})"
            )
    x0, y0, x1, y1 = planning.workspace
    cells = ((x1 - x0) / g.grid_resolution + 1) * ((y1 - y0) / g.grid_resolution + 1)
    if cells > MAX_GRID_CELLS:
        raise ValueError(
            f"planning.global_planner.grid_resolution = {g.grid_resolution:g}: {cells:.3g} cells over the workspace;"
            f" expected at most {MAX_GRID_CELLS:g} (a coarser grid or a smaller workspace)"
        )
    local = planning.local.mpa
    if local.population * local.iterations > MAX_LOCAL_EVALUATIONS:
        raise ValueError(
            f"planning.local.mpa: population {local.population} x iterations {local.iterations} evaluations every"
            f" cycle; expected at most {MAX_LOCAL_EVALUATIONS}"
        )


def load_sim_scenario(sim: SimConfig) -> ScenarioInfo:
    """The scenario named by sim.scenario, through the sim host (ValueError naming the key)."""
    try:
        return load_scenario(sim.scenario)
    except (ValueError, OSError) as exc:  # OSError: e.g. a name too long for a file path
        raise ValueError(f"sim.scenario = {sim.scenario!r}: {exc}") from None


def _same_pose(a: PoseConfig, b: PoseConfig) -> bool:
    return (
        math.isclose(a.x, b.x, abs_tol=1e-6)
        and math.isclose(a.y, b.y, abs_tol=1e-6)
        and abs(math.remainder(a.yaw - b.yaw, math.tau)) <= 1e-6
    )


def _pose_text(p: PoseConfig) -> str:
    return f"(x {p.x:g}, y {p.y:g}, yaw {p.yaw:g})"


# --------------------------------------------------------------------------- loading
def _model_at(model: type[BaseModel], loc: tuple[Any, ...]) -> type[BaseModel] | None:
    """The model class found by following `loc` through nested fields (None if it leaves models)."""
    current: Any = model
    for part in loc:
        if isinstance(part, int):
            continue
        if not (isinstance(current, type) and issubclass(current, BaseModel)):
            return None
        field = current.model_fields.get(str(part))
        if field is None:
            return None
        current = _first_model(field.annotation)
        if current is None:
            return None
    return current if isinstance(current, type) and issubclass(current, BaseModel) else None


def _first_model(annotation: Any) -> type[BaseModel] | None:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in getattr(annotation, "__args__", ()) or ():
        found = _first_model(arg)
        if found is not None:
            return found
    return None


def _describe(err: ErrorDetails) -> str:
    loc = tuple(p for p in err["loc"])
    key = ".".join(f"[{p}]" if isinstance(p, int) else str(p) for p in loc).replace(".[", "[")
    kind = err["type"]
    msg = str(err["msg"]).removeprefix("Value error, ")
    if kind == "extra_forbidden":
        parent = _model_at(DaemonConfig, loc[:-1])
        known = sorted(parent.model_fields) if parent is not None else []
        return f"{key}: unknown key" + (f"; expected one of: {', '.join(known)}" if known else "")
    if kind == "missing":
        return f"{key}: missing; this key is required"
    if not key:  # a check across keys: the message names them
        return msg
    value = err.get("input")
    shown = "" if isinstance(value, (dict, list)) else f" = {value!r}"
    return f"{key}{shown}: {_expectation(msg)}"


def _expectation(msg: str) -> str:
    """pydantic's "Input should be X" as "expected X" (other messages unchanged)."""
    m = re.match(r"^(?:Input|String|Value|List|Tuple|Dictionary|Number) should (be|match|have) (.*)$", msg, re.S)
    if not m:
        return msg
    verb, rest = m.groups()
    if verb == "match":
        return f"expected a string matching {rest.removeprefix('pattern ')}"
    return f"expected {rest}"


def _non_finite(value: Any, key: str = "") -> list[str]:
    """Every key of a decoded TOML table whose value is (or holds) inf or nan, as an error line."""
    if isinstance(value, float) and not math.isfinite(value):
        return [f"{key} = {value!r}: expected a finite number (inf and nan are not allowed)"]
    if isinstance(value, dict):
        return [e for k, v in value.items() for e in _non_finite(v, f"{key}.{k}" if key else str(k))]
    if isinstance(value, (list, tuple)):
        return [e for i, v in enumerate(value) for e in _non_finite(v, f"{key}[{i}]")]
    return []


def parse_config(data: dict[str, Any], source: str = "<config>") -> DaemonConfig:
    """Validate a decoded TOML table; ConfigError (one line) names the key, value and expectation.

    Strict, once for every key: no inf or nan anywhere (TOML has ``inf`` and ``nan`` literals), and
    no coercion (``"5"`` or ``"Infinity"`` where a number is expected, ``true`` for a number, ``2.0``
    for an integer are errors). The table is validated in pydantic's strict JSON mode, which keeps
    TOML arrays valid for tuple fields and strings valid for paths and enumerations.
    """
    bad = _non_finite(data)
    if bad:
        raise ConfigError(f"{source}: {'; '.join(bad)}")
    try:
        text = json.dumps(data, default=str, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{source}: cannot read the configuration table: {exc}") from None
    try:
        return DaemonConfig.model_validate_json(text, strict=True)
    except ValidationError as exc:
        problems = "; ".join(_describe(e) for e in exc.errors(include_url=False))
        raise ConfigError(f"{source}: {problems}") from None


def load_config(path: str | Path) -> DaemonConfig:
    """Read and validate the TOML file at `path`."""
    source = Path(path)
    try:
        text = source.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{source}: cannot read the configuration: {exc.strerror or exc}") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{source}: not UTF-8 text: {exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML: {exc}") from None
    return parse_config(data, str(source))


__all__ = [
    "CameraSection",
    "ConfigError",
    "ControlConfig",
    "DaemonConfig",
    "GoalConfig",
    "GoalLimits",
    "MotorFaultPolicy",
    "PerceptionSection",
    "PoseConfig",
    "SafetyConfig",
    "SimConfig",
    "StalePolicy",
    "TelemetryConfig",
    "load_config",
    "load_sim_scenario",
    "parse_config",
]
