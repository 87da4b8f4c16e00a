"""Local planning: the dynamic window, scored with the minimum pseudo distance while following the
global path, then refined by MPA inside the window (the paper's method); and the textbook DWA
(heading + clearance + velocity towards the goal) as the baseline.

Scores are maximised; inadmissible candidates (Va, eq 10) score -inf.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from robotd.description import RobotParams

from . import path as pathlib
from .critics import CriticContext, paper_critics
from .critics import evaluate as evaluate_critics
from .dynamic_window import (
    RolloutEvaluation,
    Window,
    body_h0,
    dynamic_window,
    evaluate_rollouts,
    sample_window,
    within_wheel_limits,
)
from .kinematics import body_points, rollout, wrap_angle
from .mpa import lean_move, minimize
from .obstacles import FloatArray, ObstacleSet, near
from .params import ClassicDWAParams, DWAParams, LocalPlannerParams
from .trail import Trail
from .variants import variant as planner_variant

_INADMISSIBLE_COST = 1e6


@dataclass(frozen=True)
class PathTarget:
    """What the paper's local planner follows: the global path near the robot and the goal.

    path: (P, 2) local piece of the global path, s: its arc lengths [m] (global values),
    s_robot: the robot's progress along the global path [m], goal: (2,), goal_distance [m].
    """

    path: FloatArray
    s: FloatArray
    s_robot: float
    goal: FloatArray
    goal_distance: float
    index: pathlib.PathIndex | None = None  # the same piece of path with its segments precomputed


@dataclass
class LocalPlan:
    v: float
    omega: float
    score: float
    trajectory: FloatArray  # (T, 3) poses of the chosen command
    candidates: int
    admissible: int
    refined: bool
    evasive: bool = False  # no admissible candidate: the one that collides last was chosen
    h0: float = math.inf  # the body's minimum pseudo distance H at the pose (< 0: inside a margin)
    critics: dict[str, float] = field(default_factory=dict)  # the chosen command's weighted critic scores


def evasion(ev: RolloutEvaluation) -> int:
    """The candidate to take when none is admissible: the one that puts the collision off longest,
    by holding it or by braking after it, whichever collides later (`t_escape`); among equals the
    slowest, then the one turning least (a turn swings the footprint's corners into the obstacle).
    Where some escape altogether (candidates backing out of the way: `reverse_candidates`), the
    one that keeps the most clearance among them."""
    u = ev.controls if ev.controls.ndim == 2 else ev.controls[:, 0, :]
    latest = np.flatnonzero(ev.t_escape >= ev.t_escape.max() - 1e-9)
    if np.isinf(ev.t_escape[latest[0]]):
        return int(latest[np.lexsort((np.abs(u[latest, 1]), -ev.clearance[latest]))[0]])
    return int(latest[np.lexsort((np.abs(u[latest, 1]), np.abs(u[latest, 0])))[0]])


def reverse_candidates(window: Window, v_c: float, robot: RobotParams, dwa: DWAParams, speed: float) -> FloatArray:
    """(C, 2) backing-up candidates (v < 0, ω) for an evasion: v down to -speed [m/s] as far as the
    braking limit reaches in one window from v_c, ω across the window; empty where the robot is
    too fast to reverse within one window, or speed is 0."""
    v_lo = max(-speed, v_c - robot.decel_max * dwa.window_time)
    v_hi = min(0.0, v_c + robot.accel_max * dwa.window_time)
    if speed <= 0.0 or v_lo >= 0.0 or v_lo > v_hi:
        return np.zeros((0, 2))
    grid = sample_window(Window(v_lo, v_hi, window.w_lo, window.w_hi), robot, dwa, v_lo, 0.0)
    return grid[grid[:, 0] < 0.0]


class LocalPlanner:
    """planner: "classic-dwa" (textbook objective, no refinement) or "dwa-mpa"/"dwa-impa"
    (pseudo-distance objective along the global path, MPA refinement with the original/improved MPA)."""

    def __init__(
        self,
        planner: str,
        robot: RobotParams,
        dwa: DWAParams,
        local: LocalPlannerParams,
        classic: ClassicDWAParams,
    ):
        self.spec = planner_variant(planner)
        self.planner = planner
        self.robot = robot
        self.dwa = dwa
        self.local = local
        self.classic = classic
        self.variant = self.spec.mpa
        self.critics = paper_critics(dwa)
        self.last_critic_scores: dict[str, FloatArray] = {}
        self._refined_critics: dict[str, float] = {}
        self._warm: FloatArray | None = None  # last refined (v, ω), a seed of the next refinement
        self._pop: FloatArray | None = None  # receding MPA: the population (N, 2) carried over cycles
        self._pop_score: FloatArray = np.zeros(0)
        self._t = 0  # receding MPA: iteration within its cycle of `iterations`

    def plan(
        self,
        pose: FloatArray,
        v_c: float,
        omega_c: float,
        obstacles: ObstacleSet,
        target: PathTarget,
        prev: tuple[float, float],
        rng: np.random.Generator,
    ) -> LocalPlan:
        """Choose (v, ω) for the next period. obstacles: true size; prev: last commanded (v, ω)."""
        robot, dwa = self.robot, self.dwa
        window = dynamic_window(v_c, omega_c, robot, dwa.window_time)
        local_obs = self._local_obstacles(pose, obstacles)
        grid = sample_window(window, robot, dwa, v_c, omega_c)
        if len(grid) == 0:  # wheel limits exclude the whole window: take its slowest corner
            grid = np.array([[window.v_lo, float(np.clip(0.0, window.w_lo, window.w_hi))]])
        refine = self.spec.refine and self.local.refine
        receding = refine and self.local.receding and self.local.segments == 1
        candidates, old, moved = grid, None, None
        if receding and self._pop is not None:
            old = np.clip(self._pop, window.lower, window.upper)
            fit = np.where(np.isfinite(self._pop_score), -self._pop_score, np.inf)
            m = self.local.mpa
            moved = lean_move(old, fit, old[int(np.argmax(self._pop_score))], self._t, m.iterations, self.variant, m.fads, m.p,
                              rng, window.lower, window.upper)
            moved = np.clip(moved, window.lower, window.upper)
            candidates = np.concatenate([grid, old, moved])
        elif refine and not receding:
            warm = self._warm
            if warm is not None and window.contains(warm[0], warm[1]) and within_wheel_limits(warm[0], warm[1], robot):
                candidates = np.vstack([grid, warm])  # last cycle's refined command (warm start)
            self._warm = None
        # one vectorised evaluation: the grid and, receding, the MPA population and its move
        ev = evaluate_rollouts(pose, candidates, local_obs, robot, dwa)
        if self.spec.objective == "classic":
            scores = self._score_classic(ev, target.goal)
        else:
            scores = self._score_paper(ev, target, prev, window)
        parts = self.last_critic_scores if self.spec.objective == "paper" else {}
        if len(candidates) > len(grid):
            scores[len(grid):] = np.where(within_wheel_limits(candidates[len(grid):, 0], candidates[len(grid):, 1], robot),
                                          scores[len(grid):], -np.inf)
        if receding:
            self._update_population(grid, scores, old, moved)
        if not ev.admissible.any():
            # nothing forwards stays clear (a moving obstacle closing in, or standing in its way):
            # backing out of its way is an evasion too, where the robot is slow enough for it
            back = reverse_candidates(window, v_c, robot, dwa, self.local.evade_reverse_speed)
            if len(back):
                candidates = np.concatenate([candidates, back])
                ev = evaluate_rollouts(pose, candidates, local_obs, robot, dwa, h0=ev.h0)
            best = evasion(ev)
            v, w = float(candidates[best, 0]), float(candidates[best, 1])
            return LocalPlan(v, w, -math.inf, ev.poses[best], len(grid), 0, False, evasive=True, h0=ev.h0)
        best = int(np.argmax(scores))
        v, w, score = float(candidates[best, 0]), float(candidates[best, 1]), float(scores[best])
        traj = ev.poses[best]
        refined = best >= len(grid) and receding
        critic_scores = {k: float(x[best]) for k, x in parts.items()}
        if refine and not receding:
            v, w, score, traj, refined = self._refine(pose, window, local_obs, target, prev, candidates, scores, rng, (v, w, score, traj))
            if refined:
                self._warm = np.array([v, w])
                critic_scores = self._refined_critics
        return LocalPlan(v, w, score, traj, len(grid), int(ev.admissible[: len(grid)].sum()), refined,
                         critics=critic_scores, h0=ev.h0)

    def back_out(
        self, pose: FloatArray, v_c: float, omega_c: float, obstacles: ObstacleSet, trail: Trail | None = None
    ) -> LocalPlan | None:
        """For a robot inside an obstacle's margin that can neither go on nor turn (Nav2's back-up
        recovery): of the backing-up commands of the window (down to -evade_reverse_speed) whose
        held rollouts go deeper into no margin, the one whose rollout ends with the body's H
        highest; of equals the one turning least, then the fastest. With a `trail`, only commands
        whose rollout keeps every covering circle within `local.back_out_trail_tolerance` of the
        paths the circles drove, for `back_out_time` (the way the robot came: nothing behind it is
        seen). None when none is left."""
        robot, dwa = self.robot, self.dwa
        window = dynamic_window(v_c, omega_c, robot, dwa.window_time)
        back = reverse_candidates(window, v_c, robot, dwa, self.local.evade_reverse_speed)
        local_obs = self._local_obstacles(pose, obstacles)
        if len(back) == 0 or len(local_obs) == 0:
            return None
        if trail is not None:
            back = back[self._on_trail(pose, back, trail)]
            if len(back) == 0:
                return None
        ev = evaluate_rollouts(pose, back, local_obs, robot, dwa, brake_check=False)
        end = np.where(np.isfinite(ev.t_collision), -np.inf, ev.h[:, -1])
        best = int(np.lexsort((back[:, 0], np.abs(back[:, 1]), -end))[0])
        if not np.isfinite(end[best]):
            return None
        return LocalPlan(float(back[best, 0]), float(back[best, 1]), -math.inf, ev.poses[best], len(back),
                         int(np.isfinite(end).sum()), False, evasive=True, h0=ev.h0)

    def _on_trail(self, pose: FloatArray, controls: FloatArray, trail: Trail) -> np.ndarray:
        """(C,) True for the held commands whose rollout keeps every covering circle within
        `local.back_out_trail_tolerance` of the trail for `local.back_out_time`."""
        dt = self.dwa.rollout_dt
        steps = max(1, math.ceil(self.local.back_out_time / dt - 1e-9))
        poses = rollout(pose, controls, dt, steps)  # (C, steps, 3)
        circles = body_points(poses, self.robot.circle_offsets)  # (C, steps, B, 2)
        return trail.distance(circles).max(axis=(1, 2)) <= self.local.back_out_trail_tolerance

    def _update_population(self, grid: FloatArray, scores: FloatArray, old: FloatArray | None, moved: FloatArray | None) -> None:
        """Receding MPA: marine memory between the population and its move (both scored in this
        cycle's state), and the grid's best in place of the worst member when it is better.
        The first cycle takes the best grid candidates."""
        n, ng = self.local.mpa.population, len(grid)
        if old is None or moved is None:
            order = np.resize(np.argsort(-scores[:ng], kind="stable")[:n], n)
            pop, pop_s = grid[order].copy(), scores[order].copy()
        else:
            s_old, s_new = scores[ng : ng + n], scores[ng + n :]
            take = s_new >= s_old
            pop = np.where(take[:, None], moved, old)
            pop_s = np.where(take, s_new, s_old)
            g = int(np.argmax(scores[:ng]))
            worst = int(np.argmin(pop_s))
            if scores[g] > pop_s[worst]:
                pop[worst], pop_s[worst] = grid[g], scores[g]
        self._pop, self._pop_score = pop, pop_s
        self._t = (self._t + 1) % self.local.mpa.iterations

    def admissible(self, pose: FloatArray, v: float, omega: float, obstacles: ObstacleSet) -> bool:
        """Whether holding (v, ω) passes the Va test (eq 10) among these true-size obstacles."""
        ev = evaluate_rollouts(pose, np.array([[v, omega]]), self._local_obstacles(pose, obstacles), self.robot, self.dwa)
        return bool(ev.admissible[0])

    def _local_obstacles(self, pose: FloatArray, obstacles: ObstacleSet) -> ObstacleSet:
        """The obstacles the rollouts can reach (moving ones within the stop horizon), inflated."""
        robot, dwa = self.robot, self.dwa
        reach = robot.v_max * dwa.horizon + robot.circumscribed_radius + dwa.obstacle_range
        return near(obstacles, pose, reach, max(dwa.horizon, dwa.stop_horizon)).inflated(robot.inflation)

    # ------------------------------------------------------------------ the paper's objective
    def _score_paper(
        self, ev: RolloutEvaluation, target: PathTarget, prev: tuple[float, float], window: Window
    ) -> FloatArray:
        """The critics' weighted sum (robotd.planning.critics); the per-critic scores of this
        evaluation are kept in `self.last_critic_scores`."""
        index = target.index if target.index is not None else pathlib.PathIndex.build(target.path, target.s)
        ctx = CriticContext(ev, index, target.s_robot, target.goal_distance, prev, self.robot, self.dwa)
        scores, parts = evaluate_critics(self.critics, ctx)
        self.last_critic_scores = parts
        return scores

    # ------------------------------------------------------------------ textbook DWA
    def _score_classic(self, ev: RolloutEvaluation, goal: FloatArray) -> FloatArray:
        c, robot = self.classic, self.robot
        u = ev.controls if ev.controls.ndim == 2 else ev.controls[:, 0, :]
        end = ev.poses[:, -1]
        bearing = np.arctan2(goal[1] - end[:, 1], goal[0] - end[:, 0])
        heading = 1.0 - np.abs(wrap_angle(bearing - end[:, 2])) / math.pi
        # dist(v, ω) of Fox et al.: the arc length to the first obstacle on the trajectory, capped
        hits = np.isfinite(ev.t_collision)
        dist = np.full(len(u), c.clearance_cap)
        dist[hits] = np.minimum(np.abs(u[hits, 0]) * ev.t_collision[hits], c.clearance_cap)
        velocity = u[:, 0] / robot.v_max

        def norm(x: FloatArray) -> FloatArray:
            top = np.max(np.abs(x[ev.admissible])) if ev.admissible.any() else 0.0
            return x / top if top > 0 else x

        score = c.w_heading * norm(heading) + c.w_clearance * norm(dist) + c.w_velocity * norm(velocity)
        return np.where(ev.admissible, score, -np.inf)

    # ------------------------------------------------------------------ MPA refinement
    def _refine(self, pose, window, obstacles, target, prev, candidates, scores, rng, incumbent):
        """MPA over the window's continuous interior (lean: one vectorised evaluation of the whole
        population per iteration). The initial population is the best grid candidates (the warm
        start, last cycle's refined command, among them) with the scores the grid evaluation
        already gave them, so the refinement costs `iterations` evaluations and nothing more."""
        lp, robot, dwa = self.local, self.robot, self.dwa
        seg = lp.segments
        lower = np.tile(window.lower, seg)
        upper = np.tile(window.upper, seg)
        if seg > 1:  # later segments may use what the accelerations reach by then
            later = dwa.horizon / seg
            lower[2:] = np.tile([robot.v_min, -robot.omega_max], seg - 1)
            upper[2:] = np.tile([robot.v_max, robot.omega_max], seg - 1)
            lower[2::2] = np.maximum(lower[2::2], window.v_lo - robot.decel_max * later)
            upper[2::2] = np.minimum(upper[2::2], window.v_hi + robot.accel_max * later)
        if np.all(upper - lower < 1e-9):
            return (*incumbent, False)
        best: dict = {"score": incumbent[2], "poses": None}
        h0 = body_h0(pose, obstacles, robot)  # one pose for every batch of the refinement

        def cost(x: FloatArray) -> FloatArray:
            u = x.reshape(-1, seg, 2)
            ok = within_wheel_limits(u[..., 0], u[..., 1], robot).all(axis=1)
            # a held rollout that collides is rejected outright (no braking test: conservative)
            ev = evaluate_rollouts(pose, u if seg > 1 else u[:, 0, :], obstacles, robot, dwa, brake_check=False, h0=h0)
            sc = np.where(ok, self._score_paper(ev, target, prev, window), -np.inf)
            i = int(np.argmax(sc))
            if sc[i] > best["score"]:
                best["score"], best["poses"] = float(sc[i]), ev.poses[i]
                self._refined_critics = {k: float(x[i]) for k, x in self.last_critic_scores.items()}
            return np.where(np.isfinite(sc), -sc, _INADMISSIBLE_COST)

        n = lp.mpa.population
        order = np.argsort(-scores, kind="stable")[:n]
        order = np.resize(order, n)  # fewer candidates than the population: repeat the best ones
        seeds = np.tile(candidates[order], (1, seg))
        f0 = np.where(np.isfinite(scores[order]), -scores[order], _INADMISSIBLE_COST)
        res = minimize(
            cost,
            lower,
            upper,
            population=n,
            iterations=lp.mpa.iterations,
            variant=self.variant,
            fads=lp.mpa.fads,
            p=lp.mpa.p,
            rng=rng,
            initial=seeds,
            initial_fitness=f0,
            lean=lp.lean,
        )
        if res.best_f >= _INADMISSIBLE_COST or -res.best_f <= incumbent[2] or best["poses"] is None:
            return (*incumbent, False)
        u = res.best_x.reshape(seg, 2)
        return float(u[0, 0]), float(u[0, 1]), float(-res.best_f), best["poses"], True
