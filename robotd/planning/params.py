"""Parameters of every planning stage, validated (the robot itself: robotd.description).

All values are SI (m, s, rad) and follow REP-103. Each model rejects unknown keys, so a typo
in a configuration file is an error that names the key rather than a silently ignored default.
Defaults are the paper's where it gives them (table 1, section 3) and the robot of section 5.1.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from robotd.description import RobotParams


class _Params(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class DWAParams(_Params):
    """Dynamic window (paper section 3, eqs 8-10) and its scoring."""

    v_resolution: float = Field(0.1, gt=0, description="linear speed sampling step [m/s]")
    omega_resolution: float = Field(0.05, gt=0, description="yaw rate sampling step [rad/s]")
    window_time: float = Field(0.1, gt=0, le=10, description="Δt of eq 9: one control period [s] (robotd: 1 / control.rate_hz unless set)")
    horizon: float = Field(3.0, gt=0, le=30, description="rollout length of each candidate [s]")
    rollout_dt: float = Field(0.25, gt=0, description="rollout sampling step [s]")
    stop_horizon: float = Field(
        8.0, gt=0, le=60, description="a robot that brakes must stay clear of moving obstacles this long [s]"
    )
    obstacle_range: float = Field(1.0, gt=0, description="obstacles farther than the rollouts can reach + this are ignored [m]")
    w_path: float = Field(10.0, ge=0, description="weight of the distance to the global path")
    w_progress: float = Field(2.0, ge=0, description="weight of the progress along the path / to the goal")
    w_heading: float = Field(0.6, ge=0, description="weight of the heading error to the path tangent")
    w_clearance: float = Field(0.4, ge=0, description="weight of the minimum pseudo distance")
    w_speed: float = Field(0.4, ge=0, description="weight of the forward speed")
    w_smooth: float = Field(0.3, ge=0, description="weight of the change of command")
    clearance_cap: float = Field(3.0, gt=0, description="pseudo distances above this score as this")

    @model_validator(mode="after")
    def _check(self) -> DWAParams:
        if self.rollout_dt > self.horizon:
            raise ValueError(f"rollout_dt ({self.rollout_dt}) must not exceed horizon ({self.horizon})")
        return self


class ClassicDWAParams(_Params):
    """Textbook DWA objective (Fox, Burgard, Thrun 1997): heading + clearance + velocity."""

    w_heading: float = Field(0.4, ge=0)
    w_clearance: float = Field(0.3, ge=0)
    w_velocity: float = Field(0.3, ge=0)
    clearance_cap: float = Field(2.0, gt=0, description="metric clearance above this scores as this [m]")


class MPAParams(_Params):
    """Marine predators algorithm settings (paper table 1; reference MPA.m)."""

    variant: Literal["original", "improved"] = "improved"
    population: int = Field(50, ge=4, le=1000)
    iterations: int = Field(60, ge=1, le=5000)
    fads: float = Field(0.1, ge=0, le=1, description="FADs probability (0.2 in the reference code)")
    p: float = Field(0.5, gt=0, description="step size control factor P")
    lean: bool = Field(False, description="one population evaluation per iteration instead of the reference code's two")


class GlobalPlannerParams(_Params):
    """Waypoint path optimised by MPA (the improved one by default)."""

    waypoints: int = Field(5, ge=1, le=20, description="free control points between start and goal (at least; the route may need more)")
    route: bool = Field(True, description="the route layer: a complete lattice search supplies the topology and the MPA's seeds")
    route_stride: int = Field(2, ge=1, le=8, description="the route lattice takes every n-th cell of the H raster")
    route_spacing: float = Field(3.0, gt=0, description="at least one control point per this much route length [m]")
    max_waypoints: int = Field(40, ge=1, le=200, description="most free control points a routed path gets")
    mpa: MPAParams = MPAParams(population=50, iterations=50)
    restarts: int = Field(2, ge=0, le=20, description="extra cold MPA runs when the warm run is not collision-free")
    first_plan_runs: int = Field(
        3, ge=1, le=20, description="independent MPA runs for a new goal's first plan (the robot waits for it anyway)"
    )
    samples_per_metre: float = Field(3.0, gt=0, le=100, description="curve samples per metre of straight-line distance in the fitness")
    grid_resolution: float = Field(0.1, gt=0, description="cell of the H raster used in the fitness [m]")
    clearance: float = Field(0.0, ge=0, description="extra hard inflation for the global path beyond the body circles [m] (the proximity penalty keeps it off obstacles softly)")
    w_collision: float = Field(1000.0, gt=0, description="penalty per metre of path inside an inflated obstacle")
    w_turn: float = Field(0.5, ge=0, description="penalty per radian of heading change [m/rad]")
    max_curvature: float = Field(0.8, gt=0, description="curvature the robot tracks at speed [1/m]")
    w_curvature: float = Field(5.0, ge=0, description="penalty per radian of turning beyond max_curvature [m/rad]")
    lead: float = Field(0.0, ge=0, description="a moving robot's path leaves along its heading for this long [m] (0: free; a fixed point ahead kept re-plans from turning away from a new obstacle)")
    improvement: float = Field(0.3, ge=0, description="a periodic re-plan is adopted only if shorter by this [m]")
    w_proximity: float = Field(1.0, ge=0, description="penalty for pseudo distance below proximity_threshold")
    proximity_threshold: float = Field(0.8, ge=0, description="pseudo distance the path keeps if it can (d0)")
    time_budget: float = Field(0.5, gt=0, description="wall-clock budget of one plan [s] (anytime)")
    replan_period: float = Field(5.0, gt=0, description="re-plan at least this often while navigating [s]")
    replan_deviation: float = Field(0.6, gt=0, description="re-plan when the robot is this far from the path [m]")
    max_failures: int = Field(4, ge=1, description="consecutive failed plans before the goal is declared unreachable")
    unreachable_after: float = Field(
        15.0, ge=0, description="... and failing for at least this long [s] (each retry is a fresh random search)"
    )
    retry_period: float = Field(0.1, gt=0, description="wait after a failed plan before the next attempt [s]")


class LocalPlannerParams(_Params):
    """MPA refinement of the best DWA command inside the window."""

    refine: bool = True
    segments: int = Field(1, ge=1, le=3, description="commands in the refined sequence (1 = a single (v, ω))")
    mpa: MPAParams = MPAParams(population=16, iterations=3)
    lean: bool = Field(True, description="per-step refinement: one population evaluation per MPA iteration (False: the reference code's two)")
    receding: bool = Field(
        False,
        description="one MPA iteration per control cycle on a population carried over cycles, scored in the same "
        "vectorised evaluation as the grid (False: a whole MPA run per step)",
    )
    lookahead: float = Field(1.0, gt=0, description="carrot distance along the global path [m]")
    track_gain: float = Field(0.6, ge=0, description="K of eq 14's tracking term: yaw rate per saturated error [rad/s]")
    track_saturation: float = Field(0.2, gt=0, description="1/μ of eq 14: the lateral error where sat() saturates [m]")
    evade_reverse_speed: float = Field(
        0.2, ge=0, le=5,
        description="when no forward command stays clear of a moving obstacle, the evasion may back up this fast "
        "[m/s], even where robot.v_min is 0 (0: never)",
    )
    back_out_time: float = Field(
        1.0, ge=0, le=10,
        description="a robot stalled inside an obstacle's margin, unable to turn, backs out of it (at up to "
        "evade_reverse_speed) for at most this long before planning forwards again [s] (0: never)",
    )
    back_out_trail_tolerance: float = Field(
        0.05, gt=0, le=5,
        description="a back-out keeps each of the body's covering circles within this distance of the paths they "
        "drove on the way the robot came (its trail: behind the robot nothing is seen) [m]",
    )
    progress_radius: float = Field(
        0.25, gt=0, le=5, description="the progress checker's radius: a robot navigating that stays within it "
        "for progress_time has made no progress [m]",
    )
    progress_time: float = Field(
        10.0, ge=0, le=600, description="after this long without progress the robot backs out for back_out_time "
        "(the back-up recovery of Nav2), then plans forwards again [s] (0: never)",
    )


class SafetyFilterParams(_Params):
    """Sigmoid scaling (eq 15) and the OSQP quadratic program over the wheel speeds."""

    enabled: bool = True
    d0: float = Field(0.8, gt=0, description="pseudo-distance alert threshold d0 (table 1: 0.8)")
    a: float = Field(2.0, gt=0, description="sigmoid curvature a (table 1)")
    escape_speed: float = Field(
        1.5, gt=0, description="v_max of eq 15 [m/s] (table 1: 1.5; clamped to the robot's wheel limits)"
    )
    gamma: float = Field(2.0, gt=0, description="pseudo distance may fall at most at rate gamma * D [1/s]")
    max_constraints: int = Field(12, ge=1, le=256, description="nearest (point, obstacle) pairs constrained")
    w_escape: float = Field(0.1, ge=0, description="weight of the ξ∇H escape push in the QP objective")
    max_iter: int = Field(
        2000, ge=10, le=100_000,
        description="OSQP iterations at most (a problem whose constraints meet at the solution, a robot wedged "
        "among margins, needs ~1000 at eps 1e-7: 0.5 ms; one that runs out brakes)",
    )
    eps: float = Field(1e-7, gt=0)


class ControllerParams(_Params):
    """Everything the controller needs; the daemon's [planning] section."""

    planner: Literal["classic-dwa", "dwa-mpa", "dwa-impa"] = "dwa-impa"
    control_period: float = Field(0.1, gt=0, le=10, description="control step [s] (10 Hz)")
    robot: RobotParams = RobotParams()
    dwa: DWAParams = DWAParams()
    classic: ClassicDWAParams = ClassicDWAParams()
    global_planner: GlobalPlannerParams = GlobalPlannerParams()
    local: LocalPlannerParams = LocalPlannerParams()
    safety: SafetyFilterParams = SafetyFilterParams()
    goal_tolerance: float = Field(0.3, gt=0, description="default goal tolerance [m]")
    yaw_tolerance: float = Field(0.1, gt=0, description="final yaw tolerance when a goal has a yaw [rad]")
    align_threshold: float = Field(
        0.6, gt=0, description="a slow robot facing this far off the path turns in place first [rad]"
    )
    align_done: float = Field(0.15, gt=0, description="turning in place ends within this of the path heading [rad]")
    workspace: tuple[float, float, float, float] = Field(
        (0.0, 0.0, 30.0, 30.0), description="xmin, ymin, xmax, ymax of the map [m]: bounds of the global planner"
    )
    moving_speed: float = Field(
        0.05, ge=0, description="obstacles faster than this [m/s] are left to the local planner, not the global one"
    )
    seed: int = Field(0, ge=0, le=2**32 - 1, description="seed of the controller's random generator")
