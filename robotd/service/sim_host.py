"""The daemon's one door to the simulated robot (firmware_sim), imported lazily.

The service never imports ``firmware_sim`` anywhere else: configuration validation asks this module
about scenarios (`load_scenario`) and fault specs (`check_fault`), and the daemon runs the twin
through `SimHost` (`start` → the driver sections pointed at the twin, `truth` → the verdict of
the twin's ground truth, `axis_states`, `stop`). Everything crossing this door is a plain typed
value of this module (no `Any`, no twin objects); `SimHost.rig` hands the twin itself to tests and
the fault bench, which switch its faults.

Units and frames: metres, seconds, radians; the twin's world frame is the map frame (REP-105).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from hal.camera.config import CameraConfig
from hal.motors.config import MotorsConfig
from hal.ultrasonic.config import UltrasonicConfig

if TYPE_CHECKING:
    from firmware_sim.rig import SimRig

    from .config import DaemonConfig


class SimHostError(RuntimeError):
    """The simulated robot could not be built or started; the message says why."""


@dataclass(frozen=True)
class ScenarioInfo:
    """What the daemon's configuration takes from a scenario: its field, start, goal, time limit.

    width, height [m]: the field [0, width] x [0, height] (map frame); start: (x, y, yaw) [m, m, rad];
    goal: (x, y) [m], goal_yaw [rad] or None (any), goal_tolerance [m]; time_limit [s].
    """

    name: str
    width: float
    height: float
    start: tuple[float, float, float]
    goal: tuple[float, float]
    goal_yaw: float | None
    goal_tolerance: float
    time_limit: float


@dataclass(frozen=True)
class TruthVerdict:
    """The twin's ground truth at one instant: time [s], pose (x, y, yaw) in the map frame,
    collided (latched) and when [s], smallest footprint clearance so far [m] (inf: none yet),
    distance travelled [m]."""

    time: float
    pose: tuple[float, float, float]
    collided: bool
    collision_time: float | None
    min_clearance: float
    distance_travelled: float


@dataclass(frozen=True)
class SimDrivers:
    """The daemon's driver sections pointed at the twin's CAN bus, ptys and camera stream."""

    motors: MotorsConfig
    ultrasonic: UltrasonicConfig
    camera: CameraConfig | None
    description: str  # one line for the log: where each part is


def load_scenario(name: str) -> ScenarioInfo:
    """The shipped scenario `name` or a scenario TOML path; ValueError saying why not."""
    from firmware_sim.world.random_field import resolve_scenario
    from firmware_sim.world.scenario import ScenarioError

    try:
        s = resolve_scenario(name)
    except (ScenarioError, ValueError) as exc:
        raise ValueError(str(exc)) from None
    return ScenarioInfo(
        name=s.name,
        width=float(s.world.width),
        height=float(s.world.height),
        start=(float(s.start.x), float(s.start.y), float(s.start.yaw)),
        goal=(float(s.goal.x), float(s.goal.y)),
        goal_yaw=None if s.goal.yaw is None else float(s.goal.yaw),
        goal_tolerance=float(s.goal.tolerance),
        time_limit=float(s.time_limit),
    )


def check_fault(text: str) -> None:
    """ValueError naming what is wrong with a fault spec KIND[:TARGET][=VALUE][@START[-END]]."""
    from firmware_sim.rig.faults import FaultError, parse_fault

    try:
        parse_fault(text)
    except FaultError as exc:
        raise ValueError(str(exc)) from None


class SimHost:
    """The twin of the configured robot for one daemon run. Blocking calls: run them in a thread."""

    def __init__(self, config: DaemonConfig, can_channel: str) -> None:
        from firmware_sim.rig import SimRig, SimRigConfig, parse_fault
        from firmware_sim.world.random_field import resolve_scenario

        sim = config.sim
        rig_cfg = SimRigConfig(
            motors=config.motors,
            ultrasonic=config.ultrasonic,
            camera_model=config.camera.model,
            robot=config.planning.robot,
            can_interface="virtual",
            can_channel=can_channel,
            tick_period=sim.tick_period,
            camera_enabled=config.camera.enabled,
            camera_fps=sim.camera_fps,
            seed=sim.seed,
        )
        try:
            self._rig = SimRig(resolve_scenario(sim.scenario), rig_cfg, faults=[parse_fault(f) for f in sim.faults])
        except Exception as exc:
            raise SimHostError(f"cannot build the simulated robot: {exc}") from exc
        self.scenario_name = sim.scenario
        self._config = config

    @property
    def rig(self) -> SimRig:
        """The twin itself (tests and the fault bench switch its faults; the daemon does not use it)."""
        return self._rig

    def start(self) -> SimDrivers:
        """Start the twin; the driver sections that reach it."""
        try:
            self._rig.start()
        except Exception as exc:
            raise SimHostError(f"cannot start the simulated robot: {exc}") from exc
        ends = self._rig.endpoints()
        cfg = self._config
        motors = cfg.motors.model_copy(update={"interface": ends.can_interface, "channel": ends.can_channel})
        ultrasonic = cfg.ultrasonic.with_ports(ends.ultrasonic_ports)
        camera = (None if ends.camera_url is None
                  else cfg.camera.driver_config(ends.camera_url).model_copy(update={"backend": "ffmpeg"}))
        ports = ", ".join(f"{n}={p}" for n, p in ends.ultrasonic_ports.items())
        text = (f"scenario {self.scenario_name}; motors on {ends.can_interface}:{ends.can_channel},"
                f" ultrasonic on {ports}, camera {ends.camera_url or 'off'}")
        return SimDrivers(motors=motors, ultrasonic=ultrasonic, camera=camera, description=text)

    def truth(self) -> TruthVerdict:
        """The twin's ground truth now (thread-safe)."""
        t = self._rig.truth()
        return TruthVerdict(time=t.time, pose=t.pose, collided=t.collided, collision_time=t.collision_time,
                            min_clearance=t.min_clearance, distance_travelled=t.distance_travelled)

    def axis_states(self) -> dict[int, str]:
        """The twin's axes by node id: their state names (e.g. IDLE, CLOSED_LOOP_CONTROL)."""
        return {int(node): str(axis["state"]) for node, axis in self._rig.odrive.snapshot()["axes"].items()}

    def stop(self) -> None:
        """Stop the twin (idempotent)."""
        self._rig.stop()
