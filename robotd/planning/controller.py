"""The controller: one `step` from observation to wheel command. It is the only control path of
the project: the daemon, the navigation benchmark and the hardware-in-the-loop tests all call it.

Per step: validate the input; manage the goal and the global plan (MPA waypoint path, re-planned
when missing, periodically, when the robot strays or when obstacles invalidate it; run inline or on
a worker by the plan runner); choose (v, ω) with the local planner (dynamic window + pseudo
distance + MPA refinement, or the textbook DWA); filter the wheel speeds through the OSQP safety
filter; report diagnostics.
"""

from __future__ import annotations

import math
import time

import numpy as np

from . import path as pathlib
from .global_planner import GlobalPlan, GlobalPlanner, PlanFailure
from .kinematics import twist_to_wheels, wheels_to_twist, wrap_angle
from .local_planner import LocalPlan, LocalPlanner, PathTarget
from .obstacles import FloatArray, ObstacleSet, near
from .params import ControllerParams
from .path_blocked import BlockedCheck, crosses, static_rows
from .plan_runner import InlineRunner, PlanRequest, PlanRunner
from .safety_filter import SafetyFilter, brake
from .trail import Trail
from .types import Command, Diagnostics, Goal, Observation
from .variants import variant as planner_variant

_PATH_SPACING = 0.1  # m, vertex spacing of the tracked path
_STALL_SPEED = 0.02  # m/s: a robot standing and choosing to stand, short of its goal, has stalled


class Controller:
    """params: the whole planning configuration; runner: where global plans run (inline by default)."""

    def __init__(self, params: ControllerParams | None = None, runner: PlanRunner | None = None):
        self.params = params or ControllerParams()
        p = self.params
        self.runner = runner or InlineRunner()
        self.spec = planner_variant(p.planner)
        gp = p.global_planner.model_copy(update={"mpa": p.global_planner.mpa.model_copy(update={"variant": self.spec.mpa})})
        self.global_planner = GlobalPlanner(gp, p.robot)
        self.local_planner = LocalPlanner(p.planner, p.robot, p.dwa, p.local, p.classic)
        self.safety = SafetyFilter(p.safety, p.robot, p.control_period)
        self.rng = np.random.default_rng(p.seed)
        self.bounds = ((p.workspace[0], p.workspace[1]), (p.workspace[2], p.workspace[3]))
        self._blocked = BlockedCheck(p.robot.inflation)
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget the goal, the plan and the last command."""
        self.goal: Goal | None = None
        self._goal_id = 0
        self.plan: GlobalPlan | None = None
        self._path = np.zeros((0, 2))
        self._s_path = np.zeros(0)
        self._index = pathlib.PathIndex.build(np.zeros((2, 2)))
        self._blocked.reset()
        self.s_robot = 0.0
        self._last_request_t = -math.inf
        self._plan_invalid = False
        self.failures = 0
        self._failing_since = 0.0
        self._now = 0.0
        self.unreachable_reason = ""
        self._unreachable_map: FloatArray | None = None
        self._request_static: ObstacleSet | None = None
        self.u_prev = np.zeros(2)
        self.prev_twist = (0.0, 0.0)
        self._reached = False
        self._aligning = False
        self._backing_since: float | None = None  # when backing out of a margin began [s]
        self._progress_at: tuple[FloatArray, float] | None = None  # where and when the robot last made progress
        self._recovering_until = -math.inf  # a no-progress back-out runs until then [s]
        robot = self.params.robot
        self.trail = Trail(robot.circle_offsets, max_step=3.0 * robot.v_max * self.params.control_period + 0.1)

    @property
    def global_path(self) -> FloatArray:
        """(P, 2) the path being followed [m], empty without one."""
        return self._path

    # ------------------------------------------------------------------ the step
    def step(self, obs: Observation) -> Command:
        t0 = time.perf_counter()
        p = self.params
        diag = Diagnostics()
        bad = _first_non_finite(obs)
        if bad:
            return self._finish(self._brake_command(diag, f"non-finite input: {bad}"), t0, "braking", diag)

        pose = np.asarray(obs.pose, dtype=float)
        self._now = float(obs.t)
        self.trail.add(pose)
        v_c, w_c = (float(x) for x in wheels_to_twist(obs.wheel_speeds, p.robot.half_track))
        self._set_goal(obs.goal)

        if self.goal is None:
            return self._finish(self._brake_command(diag, "no goal"), t0, "idle", diag)
        dist_goal = float(np.hypot(self.goal.x - pose[0], self.goal.y - pose[1]))
        if self._reached or dist_goal <= self.goal.tolerance:
            return self._at_goal(obs, pose, v_c, w_c, diag, t0)
        if self.unreachable_reason and not self._map_changed(obs.obstacles):
            return self._finish(self._brake_command(diag, self.unreachable_reason), t0, "unreachable", diag)

        if not self.spec.global_path:
            target = self._straight_target(pose, dist_goal)
        else:
            self._manage_global_plan(obs, pose, diag)
            if self.unreachable_reason:
                return self._finish(self._brake_command(diag, self.unreachable_reason), t0, "unreachable", diag)
            if len(self._path) == 0:
                return self._finish(self._brake_command(diag, "waiting for a global plan"), t0, "navigating", diag)
            target = self._path_target(pose, dist_goal)
            if self._no_progress(pose):
                back = self.local_planner.back_out(pose, v_c, w_c, obs.obstacles, self.trail)
                if back is not None:
                    diag.reason = f"no progress for {p.local.progress_time:g} s: backing out"
                    u_back = twist_to_wheels(back.v, back.omega, p.robot.half_track)
                    return self._finish(self._filtered(pose, u_back, obs.obstacles, diag, back.v), t0, "navigating", diag)
                self._recovering_until = -math.inf
            heading_error = self._path_heading_error(pose)
            if abs(v_c) < 0.15 and abs(heading_error) > p.align_threshold:
                self._aligning = True
            if self._aligning and self._start_turn(pose, w_c, obs.obstacles, diag, heading_error):
                return self._finish(self._filtered(pose, diag.extra.pop("_turn"), obs.obstacles, diag), t0, "navigating", diag)
            self._aligning = False

        local = self.local_planner.plan(pose, v_c, w_c, obs.obstacles, target, self.prev_twist, self.rng)
        diag.dwa_candidates, diag.dwa_admissible, diag.best_score = local.candidates, local.admissible, local.score
        diag.local_trajectory = local.trajectory
        diag.extra["refined"] = local.refined
        diag.extra["critics"] = local.critics
        if (
            self.spec.global_path
            and not local.evasive
            and abs(local.v) < _STALL_SPEED
            and abs(v_c) < _STALL_SPEED
            and self._start_turn(pose, w_c, obs.obstacles, diag, self._path_heading_error(pose, p.local.lookahead))
        ):
            # stalled: the window of a standing robot (v <= accel x period) holds no move whose
            # rollout follows a bending path as closely as standing on it does (a local minimum at
            # the tip of a wall): face the carrot one look-ahead along the path instead
            return self._finish(self._filtered(pose, diag.extra.pop("_turn"), obs.obstacles, diag), t0, "navigating", diag)
        back = self._back_out(pose, v_c, w_c, local, obs.obstacles)
        if back is not None:
            diag.reason = "stalled inside an obstacle's margin: backing out"
            u_back = twist_to_wheels(back.v, back.omega, p.robot.half_track)
            return self._finish(self._filtered(pose, u_back, obs.obstacles, diag, back.v), t0, "navigating", diag)
        v, omega = local.v, local.omega
        if self.spec.track and not local.evasive:
            omega = self._track(pose, local.v, local.omega, w_c)
        if self.spec.global_path and not local.evasive and self._plan_invalid and self._blocked_near(obs.obstacles):
            # the path runs into an obstacle within reach and no re-plan has replaced it yet (an
            # asynchronous planner's is still out, or one failed): brake at the limit until one
            # does, rather than follow the path on towards the obstacle
            v_cap = max(p.robot.v_min, v_c - p.robot.decel_max * p.control_period)
            if v > v_cap:
                v = v_cap
                diag.reason = "path blocked ahead: slowing until the re-plan"
        u_ref = twist_to_wheels(v, omega, p.robot.half_track)
        v_floor = None
        if local.evasive:
            diag.reason = "no admissible command in the dynamic window: evading"
            if v < 0.0:
                diag.reason = "no admissible command forwards: backing out of a moving obstacle's way"
                v_floor = v
        return self._finish(self._filtered(pose, u_ref, obs.obstacles, diag, v_floor), t0, "navigating", diag)

    def _back_out(self, pose: FloatArray, v_c: float, w_c: float, local: LocalPlan, obstacles: ObstacleSet) -> LocalPlan | None:
        """The back-out of `LocalPlanner.back_out` when the robot is inside a margin (H < 0) and
        stalled there (it chose to stand and could not turn), and then on each cycle while still
        inside, for at most `local.back_out_time`; None otherwise."""
        p = self.params
        inside = self.spec.global_path and not local.evasive and local.h0 < 0.0
        if not inside or p.local.back_out_time <= 0.0:
            self._backing_since = None
            return None
        if self._backing_since is None:
            if abs(local.v) >= _STALL_SPEED or abs(v_c) >= _STALL_SPEED:
                return None
            self._backing_since = self._now
        elif self._now - self._backing_since > p.local.back_out_time:
            self._backing_since = None
            return None
        back = self.local_planner.back_out(pose, v_c, w_c, obstacles, self.trail)
        if back is None:
            self._backing_since = None
        return back

    def _no_progress(self, pose: FloatArray) -> bool:
        """Nav2's progress checker: True when the robot has stayed within `local.progress_radius`
        of one point for `local.progress_time` while navigating (wedged where it can neither turn
        nor go on: a rounded shelf end behind it, a bulge of the wall map ahead), and then for
        `local.back_out_time` while it backs out; the clock starts again after that."""
        lp = self.params.local
        if lp.progress_time <= 0 or lp.back_out_time <= 0:
            return False
        if self._now < self._recovering_until:
            return True
        if self._progress_at is None or float(np.hypot(*(pose[:2] - self._progress_at[0]))) > lp.progress_radius:
            self._progress_at = (pose[:2].copy(), self._now)
            return False
        if self._now - self._progress_at[1] < lp.progress_time:
            return False
        self._recovering_until = self._now + lp.back_out_time
        self._progress_at = (pose[:2].copy(), self._recovering_until)
        return True

    def _map_changed(self, obstacles: ObstacleSet) -> bool:
        """For a goal proven unreachable: True (and the verdict withdrawn) once the static
        obstacles differ from the map the proof was made on (an obstacle moved away)."""
        if self._unreachable_map is None:
            return False
        rows = static_rows(_static(obstacles, self.params.moving_speed))
        if rows.shape == self._unreachable_map.shape and np.array_equal(rows, self._unreachable_map):
            return False
        self.unreachable_reason = ""
        self._unreachable_map = None
        self._last_request_t = -math.inf
        return True

    # ------------------------------------------------------------------ goal handling
    def _set_goal(self, goal: Goal | None) -> None:
        if goal == self.goal:
            return
        self.goal = goal
        self._goal_id += 1
        self.plan = None
        self._path = np.zeros((0, 2))
        self._s_path = np.zeros(0)
        self._index = pathlib.PathIndex.build(np.zeros((2, 2)))
        self._blocked.reset()
        self.s_robot = 0.0
        self._last_request_t = -math.inf
        self.failures = 0
        self.unreachable_reason = ""
        self._unreachable_map = None
        self._reached = False
        self._progress_at = None
        self._recovering_until = -math.inf

    def _at_goal(self, obs: Observation, pose: FloatArray, v_c: float, w_c: float, diag: Diagnostics, t0: float) -> Command:
        p = self.params
        assert self.goal is not None
        if self.goal.yaw is not None:
            err = float(wrap_angle(self.goal.yaw - pose[2]))
            if abs(err) > p.yaw_tolerance:
                u_ref = twist_to_wheels(0.0, self._turn_rate(err, w_c), p.robot.half_track)
                diag.reason = "aligning to the goal yaw"
                return self._finish(self._filtered(pose, u_ref, obs.obstacles, diag), t0, "navigating", diag)
        self._reached = True
        return self._finish(self._brake_command(diag, "goal reached"), t0, "goal_reached", diag)

    def _track(self, pose: FloatArray, v: float, omega: float, w_c: float) -> float:
        """Eq 14's tracking term x_d(V) + K sat(μ e): the chosen yaw rate plus a saturated
        correction of the signed lateral error e to the path, kept inside the dynamic window."""
        p = self.params
        k, width = p.local.track_gain, p.local.track_saturation
        if k <= 0 or len(self._path) < 2 or v <= 0.05:
            return omega
        proj = self._near_index().project(pose[:2])
        if float(proj.distance) > 2 * width:
            return omega  # far off (avoiding something): leave it to the planner
        a = pathlib.point_at(self._path, float(proj.s), self._s_path)
        left = -math.sin(float(proj.heading)) * (pose[0] - a[0]) + math.cos(float(proj.heading)) * (pose[1] - a[1])
        corrected = omega - k * float(np.clip(left / width, -1.0, 1.0))
        dw = p.robot.alpha_max * p.dwa.window_time
        return float(np.clip(corrected, max(-p.robot.omega_max, w_c - dw), min(p.robot.omega_max, w_c + dw)))

    def _turn_rate(self, err: float, w_c: float) -> float:
        """Yaw rate that turns in place towards a heading error err [rad], within the window."""
        p = self.params
        dw = p.robot.alpha_max * p.control_period
        # no faster than what can still stop at the target: ω <= sqrt(2 α |err|)
        limit = min(p.robot.omega_max, math.sqrt(2.0 * p.robot.alpha_max * abs(err)))
        omega = float(np.clip(2.0 * err, -limit, limit))
        return float(np.clip(omega, w_c - dw, w_c + dw))

    def _start_turn(self, pose: FloatArray, w_c: float, obstacles: ObstacleSet, diag: Diagnostics, err: float) -> bool:
        """Turn in place towards a heading error err [rad] if it exceeds align_done and turning
        passes the admissibility test; the wheel speeds go to diag.extra["_turn"]."""
        p = self.params
        if abs(err) <= p.align_done:
            return False
        # the short way first; the long way round when the short one is not admissible or the
        # safety filter would stop it (a body circle already inside a margin may not go deeper)
        for e in (err, err - math.copysign(2.0 * math.pi, err)):
            omega = self._turn_rate(e, w_c)
            if abs(omega) < 1e-6 or not self.local_planner.admissible(pose, 0.0, omega, obstacles):
                continue
            u = twist_to_wheels(0.0, omega, p.robot.half_track)
            if p.safety.enabled and not self._turn_passes(pose, u, omega, obstacles):
                continue
            self._aligning = True
            diag.reason = "turning onto the path"
            diag.extra["_turn"] = u
            return True
        return False

    def _turn_passes(self, pose: FloatArray, u: FloatArray, omega: float, obstacles: ObstacleSet) -> bool:
        """Whether the safety filter keeps at least half of a turn in place's yaw rate."""
        p = self.params
        reach = p.robot.circumscribed_radius + p.robot.v_max * 1.0 + 1.0
        res = self.safety.filter(pose, u, self.u_prev, near(obstacles, pose, reach).inflated(p.robot.inflation))
        w = float(wheels_to_twist(res.u, p.robot.half_track)[1])
        return res.status != "braking" and w * omega >= 0.5 * omega * omega

    def _path_heading_error(self, pose: FloatArray, ahead: float = 0.4) -> float:
        """Direction from the robot's progress point to the path point `ahead` [m] further on,
        minus the robot's yaw [rad] (0.4 m: the path's tangent)."""
        pts = pathlib.point_at(self._path, [self.s_robot, self.s_robot + ahead], self._s_path)
        d = pts[1] - pts[0]
        if np.hypot(*d) < 1e-6:
            return 0.0
        return float(wrap_angle(math.atan2(d[1], d[0]) - pose[2]))

    # ------------------------------------------------------------------ global plan
    def _manage_global_plan(self, obs: Observation, pose: FloatArray, diag: Diagnostics) -> None:
        p, gp = self.params, self.params.global_planner
        assert self.goal is not None
        try:
            result = self.runner.poll()
        except Exception as exc:  # a crashed worker must not take the controller down
            result = None
            self._register_failure(f"global planner failed: {exc!r}")
        if result is not None:
            diag.replanned = True
            diag.replan_ms = result.plan.wall_s * 1e3
            diag.extra["mpa_history"] = list(result.plan.history)
            if result.request.goal_id == self._goal_id:
                diag.adopted_plan = self._adopt(result.plan, pose, result.request.reason)

        static = _static(obs.obstacles, p.moving_speed)
        reason = self._replan_reason(obs.t, pose, static)
        if reason and not self.runner.busy:
            request = PlanRequest(
                start=pose[:2].copy(),
                goal=self.goal.xy,
                obstacles=static,
                bounds=self.bounds,
                seed=int(self.rng.integers(2**31)),
                warm_start=self.plan,
                goal_id=self._goal_id,
                start_heading=float(pose[2]) if abs(self.prev_twist[0]) > 0.05 else None,
                reason=reason,
                runs=gp.first_plan_runs if self.plan is None else 1,
            )
            self._last_request_t = obs.t
            self._request_static = static
            t_submit = time.perf_counter()
            submitted = self.runner.submit(self.global_planner, request)
            if isinstance(self.runner, InlineRunner):
                diag.inline_plan_ms = (time.perf_counter() - t_submit) * 1e3
            if submitted:
                diag.extra["replan_reason"] = reason
                result = self.runner.poll() if isinstance(self.runner, InlineRunner) else None
                if result is not None:
                    diag.replanned = True
                    diag.replan_ms = result.plan.wall_s * 1e3
                    diag.extra["mpa_history"] = list(result.plan.history)
                    diag.adopted_plan = self._adopt(result.plan, pose, reason)
        diag.global_path = self._path

    def _replan_reason(self, t: float, pose: FloatArray, static: ObstacleSet) -> str:
        gp = self.params.global_planner
        if self.failures and t - self._last_request_t < gp.retry_period:
            return ""  # the last plan failed: give the world a moment before trying again
        if self.plan is None:
            return "no plan" if t - self._last_request_t >= self.params.control_period * 0.5 else ""
        if self._plan_invalid or not self._remaining_path_free(static):
            self._plan_invalid = True
            return "obstacles block the path"
        proj = self._near_index().project(pose[:2])
        if float(proj.distance) > gp.replan_deviation:
            return "robot strayed from the path"
        if t - self._last_request_t >= gp.replan_period:
            return "periodic improvement"
        return ""

    def _blocked_near(self, obstacles: ObstacleSet) -> bool:
        """Whether a static obstacle reaches the path within the stretch the rollouts can cover
        (from 0.3 m beyond the robot's progress point, as the blocked check, to v_max x horizon + the
        circumscribed radius)."""
        p = self.params
        reach = p.robot.v_max * p.dwa.horizon + p.robot.circumscribed_radius
        lo, hi = np.searchsorted(self._s_path, [self.s_robot + 0.3, self.s_robot + reach])
        return crosses(self._path[int(lo) : int(hi) + 1], _static(obstacles, p.moving_speed), p.robot.inflation)[0]

    def _remaining_path_free(self, static: ObstacleSet) -> bool:
        if len(static) == 0:
            return True
        ahead = self._path[int(np.searchsorted(self._s_path, self.s_robot + 0.3)) :]
        return self._blocked.path_free(ahead, static)

    def _adopt(self, plan: GlobalPlan, pose: FloatArray, reason: str = "") -> bool:
        """Take the plan if it is collision-free (and, for a periodic re-plan, worth the change);
        True if it became the path followed."""
        if plan.collision_free and reason == "periodic improvement" and self.plan is not None and not self._plan_invalid:
            remaining = float(self._s_path[-1]) - self.s_robot
            if plan.length > remaining - self.params.global_planner.improvement:
                return False  # not worth a change of path
        if plan.collision_free:
            self.plan = plan
            self._path = pathlib.resample(plan.path, _PATH_SPACING)
            self._s_path = pathlib.arc_length(self._path)
            self._index = pathlib.PathIndex.build(self._path, self._s_path)
            self._blocked.reset()
            self.s_robot = float(self._index.project(pose[:2]).s)
            self._plan_invalid = False
            self.failures = 0
            return True
        if plan.failure in (PlanFailure.GOAL_OUTSIDE, PlanFailure.NO_ROUTE):
            self.unreachable_reason = plan.reason
            # proven on the map the plan saw: re-checked when that map changes
            self._unreachable_map = static_rows(self._request_static) if self._request_static is not None else None
            return False
        self._register_failure(plan.reason, plan.failure)
        return False

    def _register_failure(self, reason: str, failure: PlanFailure = PlanFailure.NOT_FOUND) -> None:
        gp = self.params.global_planner
        self.failures += 1
        if self.failures == 1:
            self._failing_since = self._now
        still_usable = self.plan is not None and not self._plan_invalid
        failing_for = self._now - self._failing_since
        # A failed search is not a proof: only the route layer's complete search (or a goal
        # outside the workspace) makes a goal unreachable. A goal inside a perceived obstacle is
        # retried (a false or passing detection on the goal is common with real sensors) and
        # unreachable once it has stayed blocked as long as the old rule's failures take; so is
        # any failure without the route layer.
        if (
            (failure is PlanFailure.GOAL_BLOCKED or not gp.route)
            and self.failures >= gp.max_failures
            and failing_for >= gp.unreachable_after
            and not still_usable
        ):
            self.unreachable_reason = f"{reason} ({self.failures} attempts in {failing_for:.0f} s)"

    def _near_index(self) -> pathlib.PathIndex:
        """The followed path from 1 m behind to 2 m ahead of the robot's progress (the part a
        projection of the robot's position can land on; the whole path costs one distance per vertex)."""
        i0, i1 = np.searchsorted(self._s_path, [self.s_robot - 1.0, self.s_robot + 2.0], side="left")
        return self._index.window(int(i0), int(i1) + 1)

    # ------------------------------------------------------------------ local targets
    def _path_target(self, pose: FloatArray, dist_goal: float) -> PathTarget:
        p = self.params
        s = self._s_path
        # progress: project onto the part of the path near the last progress only
        i0, i1 = np.searchsorted(s, [self.s_robot - 1.0, self.s_robot + 2.0], side="left")
        i1 = min(int(i1) + 1, len(s))
        if i1 - i0 >= 2:
            self.s_robot = float(self._index.window(int(i0), i1).project(pose[:2]).s)
        ahead = p.robot.v_max * p.dwa.horizon + p.local.lookahead + 1.0
        j0, j1 = np.searchsorted(s, [self.s_robot - 0.5, self.s_robot + ahead], side="left")
        j1 = min(int(j1) + 1, len(s))
        if j0 >= len(s) - 1:
            j0 = len(s) - 2
        index = self._index.window(int(j0), max(j1, int(j0) + 2))
        assert self.goal is not None
        return PathTarget(index.points, index.s, self.s_robot, self.goal.xy, dist_goal, index)

    def _straight_target(self, pose: FloatArray, dist_goal: float) -> PathTarget:
        assert self.goal is not None
        line = np.stack([pose[:2], self.goal.xy])
        s = np.array([0.0, dist_goal])
        return PathTarget(line, s, 0.0, self.goal.xy, dist_goal, pathlib.PathIndex.build(line, s))

    # ------------------------------------------------------------------ output
    def _filtered(self, pose: FloatArray, u_ref: FloatArray, obstacles: ObstacleSet, diag: Diagnostics,
                  v_min: float | None = None) -> FloatArray:
        p = self.params
        diag.reference = (float(u_ref[0]), float(u_ref[1]))
        if not p.safety.enabled:
            return u_ref
        reach = p.robot.circumscribed_radius + p.robot.v_max * 1.0 + 1.0
        local = near(obstacles, pose, reach).inflated(p.robot.inflation)
        res = self.safety.filter(pose, u_ref, self.u_prev, local, v_min)
        diag.qp_status, diag.qp_ms, diag.xi = res.status, res.qp_ms, res.xi
        diag.min_pseudo_distance = res.h
        if res.reason:
            diag.reason = res.reason
        return res.u

    def _brake_command(self, diag: Diagnostics, reason: str) -> FloatArray:
        diag.reason = reason
        diag.global_path = self._path
        return brake(self.u_prev, self.params.robot.wheel_accel_max, self.params.control_period)

    def _finish(self, u: FloatArray, t0: float, status: str, diag: Diagnostics) -> Command:
        p = self.params
        u = np.asarray(u, dtype=float)
        self.u_prev = u
        v, w = (float(x) for x in wheels_to_twist(u, p.robot.half_track))
        self.prev_twist = (v, w)
        if status == "navigating" and diag.qp_status == "braking":
            status = "braking"
        if not len(diag.global_path):
            diag.global_path = self._path
        # the step's own time: a global plan computed inline is reported apart (inline_plan_ms,
        # replan_ms); a plan computed by the worker costs this step nothing but its adoption, which counts
        diag.step_ms = max(0.0, (time.perf_counter() - t0) * 1e3 - diag.inline_plan_ms)
        return Command(wheel_speeds=u, v=v, omega=w, status=status, diagnostics=diag)


def _static(obstacles: ObstacleSet, moving_speed: float) -> ObstacleSet:
    if len(obstacles) == 0:
        return obstacles
    speed = np.hypot(obstacles.velocity[:, 0], obstacles.velocity[:, 1])
    return obstacles.subset(np.flatnonzero(speed <= moving_speed))


def _first_non_finite(obs: Observation) -> str:
    """Name of the first non-finite part of the observation, or ""."""
    if not math.isfinite(obs.t):
        return "time"
    if np.shape(obs.pose) != (3,) or not np.all(np.isfinite(obs.pose)):
        return "pose"
    if np.shape(obs.wheel_speeds) != (2,) or not np.all(np.isfinite(obs.wheel_speeds)):
        return "wheel speeds"
    if not obs.obstacles.is_finite():
        return "obstacles"
    return ""
