"""Global path: a clamped cubic B-spline from the robot to the goal whose free control points are
optimised by the marine predators algorithm (the improved variant by default).

Fitness of a candidate (all candidates at once, vectorised over the population):

    length + w_collision * (metres of path with H < 0) * (1 + depth) + w_turn * heading change
           + w_curvature * turning beyond max_curvature + w_proximity * ∫ max(0, threshold - H) ds

with H the minimum pseudo distance of the obstacles inflated by the body-circle radius, the safety
margin and an extra global clearance, read from a raster (clearance_map). The returned path is
checked against the exact pseudo distance of the obstacles inflated without the extra clearance.
The computation is anytime: it stops at its wall-clock budget and returns the best path so far.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robotd.description import RobotParams

from . import path as pathlib
from .clearance_map import ClearanceMap, build_clearance_map
from .mpa import minimize
from .obstacles import FloatArray, ObstacleSet, min_pseudo_distance
from .params import GlobalPlannerParams
from .route import Route, RouteStatus, find_route

Bounds = tuple[tuple[float, float], tuple[float, float]]
_DETOUR = 1.4


class PlanFailure(StrEnum):
    """Why a plan is not collision-free (NONE when it is)."""

    NONE = ""
    GOAL_OUTSIDE = "goal outside the workspace"
    GOAL_BLOCKED = "goal inside an obstacle"
    NO_ROUTE = "no route"  # proven by the complete search on the known map
    NOT_FOUND = "not found within the budget"  # the optimiser's best path still collides
    PLANNER_ERROR = "planner error"  # the worker raised or died


@dataclass
class GlobalPlan:
    """path: (P, 2) densely sampled curve [m]; control: (K+2, 2) control points incl. start and goal."""

    path: FloatArray
    control: FloatArray
    length: float
    collision_free: bool
    fitness: float
    min_pseudo_distance: float
    history: list[float] = field(default_factory=list)
    iterations: int = 0
    evaluations: int = 0
    wall_s: float = 0.0
    reason: str = ""
    failure: PlanFailure = PlanFailure.NONE
    route: FloatArray | None = None  # the route layer's polyline (R, 2) [m], None without one


class GlobalPlanner:
    """Plans with `params.mpa` (variant, population, iterations) for the robot's geometry."""

    def __init__(self, params: GlobalPlannerParams, robot: RobotParams):
        self.params = params
        self.robot = robot

    def plan(
        self,
        start: ArrayLike,
        goal: ArrayLike,
        obstacles: ObstacleSet,
        bounds: Bounds,
        rng: np.random.Generator,
        warm_start: GlobalPlan | None = None,
        start_heading: float | None = None,
        runs: int = 1,
    ) -> GlobalPlan:
        """Plan from start (2,) to goal (2,) among true-size obstacles inside bounds ((xmin, ymin), (xmax, ymax)).

        start_heading [rad]: for a robot already moving, the curve's second control point is fixed
        `lead` metres ahead along it, so the new path leaves the way the robot is going.
        runs: independent MPA runs whose best is kept (the first one warm-started); then up to
        `restarts` more while no run is collision-free; all within `time_budget`.
        """
        t0 = time.perf_counter()
        prm, robot = self.params, self.robot
        start = np.asarray(start, dtype=float)[:2]
        goal = np.asarray(goal, dtype=float)[:2]
        exact = obstacles.inflated(robot.inflation)
        planning = obstacles.inflated(robot.inflation + prm.clearance)
        wall = robot.inflation
        lo = np.array(bounds[0], dtype=float) + wall
        hi = np.array(bounds[1], dtype=float) - wall

        if np.any(goal < lo) or np.any(goal > hi):
            return self._failed(start, goal, t0, "goal outside the workspace (with the robot's radius)", PlanFailure.GOAL_OUTSIDE)
        if len(exact) and min_pseudo_distance(goal, exact) < 0:
            return self._failed(start, goal, t0, "goal inside an obstacle (with the robot's radius)", PlanFailure.GOAL_BLOCKED)

        cmap = build_clearance_map(planning, np.array(bounds[0]), np.array(bounds[1]), prm.grid_resolution)
        straight = float(np.linalg.norm(goal - start))
        route: Route | None = None
        k = prm.waypoints
        expected = _DETOUR * straight  # expected path length [m]
        if prm.route:
            route = find_route(cmap, start, goal, lo, hi, prm.route_stride)
            if route.status is RouteStatus.NO_ROUTE:
                return self._failed(
                    start, goal, t0, "no route to the goal for the robot's footprint (complete search of the known map)",
                    PlanFailure.NO_ROUTE,
                )
            if route.status is RouteStatus.FOUND:
                corners = len(route.polyline) - 2
                k = int(np.clip(max(prm.waypoints, 2 * corners + 3, math.ceil(route.length / prm.route_spacing)), 1, prm.max_waypoints))
                expected = 1.2 * route.length
        # the curve is sampled for the expected path length
        n_samples = int(np.clip(prm.samples_per_metre * expected, 40, 1500))
        fixed_head = [start]
        if start_heading is not None and prm.lead > 0:
            ahead = start + prm.lead * np.array([np.cos(start_heading), np.sin(start_heading)])
            fixed_head.append(np.clip(ahead, lo, hi))
        nh = len(fixed_head)
        basis = pathlib.bspline_basis(k + nh + 1, n_samples)
        # Samples near the start are forgiven when the robot already stands inside the clearance band.
        start_inside = cmap.lookup(start) < 0
        forgive = np.linspace(0, 1, n_samples) * expected < 0.6 if start_inside else None

        # The fixed end points' share of every curve, then one matrix product for the free points.
        ends = basis[:, :nh] @ np.array(fixed_head) + basis[:, -1:] * goal  # (S, 2)
        inner = np.ascontiguousarray(basis[:, nh:-1])  # (S, K)

        def curves(x: FloatArray) -> FloatArray:
            n = x.shape[0]
            free = x.reshape(n, k, 2).transpose(1, 0, 2).reshape(k, 2 * n)  # (K, N*2)
            return (inner @ free).reshape(-1, n, 2).transpose(1, 0, 2) + ends

        def fitness(x: FloatArray) -> FloatArray:
            return _path_cost(curves(x), cmap, prm, forgive)

        lower = np.tile(lo, k)
        upper = np.tile(hi, k)
        seeds = [np.linspace(start, goal, k + 2)[1:-1].ravel()]
        route_seeds = None
        if route is not None and route.status is RouteStatus.FOUND:
            base = _route_seed(route.polyline, k)
            seeds = [np.clip(base.ravel(), np.tile(lo, k), np.tile(hi, k))]
            m = prm.mpa.population // 2
            sigma = np.linspace(0.05, 0.5, m)[:, None]
            route_seeds = np.clip(base.ravel()[None, :] + sigma * rng.normal(size=(m, 2 * k)), np.tile(lo, k), np.tile(hi, k))
        if warm_start is not None and warm_start.control.shape == (k + 2 + (nh - 1), 2):
            seeds.insert(0, np.clip(warm_start.control[nh:-1].ravel(), lower, upper))
        elif warm_start is not None and len(warm_start.path) >= 2:
            s = pathlib.arc_length(warm_start.path)
            pts = pathlib.point_at(warm_start.path, np.linspace(0, s[-1], k + 2)[1:-1], s)
            seeds.insert(0, np.clip(pts.ravel(), lower, upper))

        best = None
        history: list[float] = []
        iterations = evaluations = 0
        for attempt in range(max(1, runs) + prm.restarts):
            remaining = prm.time_budget - (time.perf_counter() - t0)
            if attempt > 0 and remaining <= 0:
                break
            if attempt >= max(1, runs) and best is not None and _collision_free(curves(best.best_x[None])[0], exact):
                break
            res = minimize(
                fitness,
                lower,
                upper,
                population=prm.mpa.population,
                iterations=prm.mpa.iterations,
                variant=prm.mpa.variant,
                fads=prm.mpa.fads,
                p=prm.mpa.p,
                rng=rng,
                lean=prm.mpa.lean,
                initial=np.concatenate(
                    [
                        np.array(seeds if attempt == 0 else seeds[-1:]),
                        route_seeds if route_seeds is not None else _via_seeds(fixed_head[-1], goal, lo, hi, k, prm.mpa.population // 2, rng),
                    ]
                ),
                time_budget=max(remaining, 1e-3),
            )
            history.extend(res.history)
            iterations += res.iterations
            evaluations += res.evaluations
            if best is None or res.best_f < best.best_f:
                best = res

        assert best is not None
        curve = curves(best.best_x[None])[0]
        h = min_pseudo_distance(curve, exact) if len(exact) else np.full(len(curve), np.inf)
        if start_inside and forgive is not None:
            h = np.where(forgive, np.inf, h)
        h_min = float(h.min())
        ok = bool(h_min >= 0.0)
        control = np.concatenate([np.array(fixed_head), best.best_x.reshape(k, 2), goal[None]])
        if not ok and route is not None and route.status is RouteStatus.FOUND:
            # the optimiser's best curve still touches something: the route's own polyline is
            # collision-free by construction (up to the raster); take it if the exact test agrees
            poly = pathlib.resample(route.polyline, 0.05)
            hp = min_pseudo_distance(poly, exact) if len(exact) else np.full(len(poly), np.inf)
            if start_inside:
                hp = np.where(pathlib.arc_length(poly) < 0.6, np.inf, hp)
            if float(hp.min()) >= 0.0:
                curve, h_min, ok, control = poly, float(hp.min()), True, np.zeros((0, 2))
        return GlobalPlan(
            path=curve,
            control=control,
            length=float(pathlib.length(curve)),
            collision_free=ok,
            fitness=float(best.best_f),
            min_pseudo_distance=h_min,
            history=history,
            iterations=iterations,
            evaluations=evaluations,
            wall_s=time.perf_counter() - t0,
            reason="" if ok else "no collision-free path found within the budget",
            failure=PlanFailure.NONE if ok else PlanFailure.NOT_FOUND,
            route=None if route is None or route.status is not RouteStatus.FOUND else route.polyline,
        )

    def _failed(self, start: FloatArray, goal: FloatArray, t0: float, reason: str, failure: PlanFailure) -> GlobalPlan:
        line = np.stack([start, goal])
        return GlobalPlan(
            path=line,
            control=line,
            length=float(np.linalg.norm(goal - start)),
            collision_free=False,
            fitness=math.inf,
            min_pseudo_distance=-math.inf,
            wall_s=time.perf_counter() - t0,
            reason=reason,
            failure=failure,
        )


def _route_seed(polyline: FloatArray, k: int) -> FloatArray:
    """(k, 2) control points along the route: one at each corner (the B-spline is pulled towards
    it), the rest spread evenly by arc length."""
    s = pathlib.arc_length(polyline)
    corners = s[1:-1]
    extra = max(0, k - len(corners))
    even = np.linspace(0.0, s[-1], extra + 2)[1:-1]
    at = np.sort(np.concatenate([corners, even]))[:k] if len(corners) <= k else np.linspace(0.0, s[-1], k + 2)[1:-1]
    return pathlib.point_at(polyline, at, s)


def _via_seeds(a: FloatArray, goal: FloatArray, lo: FloatArray, hi: FloatArray, k: int, m: int, rng: np.random.Generator) -> FloatArray:
    """(m, 2k) initial individuals: k control points spread evenly along a -> v1 [-> v2] -> goal for
    random via points in the box (half the seeds with one, half with two). Unlike uniformly random
    control points (eq 16), which draw wild curves that cross most obstacles, these are plausible
    detours of many different shapes, around the ends of long walls too."""
    vias = lo + rng.random((m, 2, 2)) * (hi - lo)
    one = np.arange(m) < m // 2
    vias[one, 1] = vias[one, 0]  # a repeated via point is a one-via polyline
    poly = np.concatenate([np.broadcast_to(a, (m, 1, 2)), vias, np.broadcast_to(goal, (m, 1, 2))], axis=1)  # (m, 4, 2)
    seg = np.linalg.norm(np.diff(poly, axis=1), axis=-1)  # (m, 3)
    cum = np.concatenate([np.zeros((m, 1)), np.cumsum(seg, axis=1)], axis=1)  # (m, 4)
    d = cum[:, -1:] * (np.arange(1, k + 1) / (k + 1))  # (m, k)
    idx = np.clip((d[:, :, None] >= cum[:, None, 1:-1]).sum(axis=2), 0, 2)  # segment of each point
    rows = np.arange(m)[:, None]
    start, end = poly[rows, idx], poly[rows, idx + 1]
    u = (d - cum[rows, idx]) / np.maximum(seg[rows, idx], 1e-9)
    pts = start + u[..., None] * (end - start)
    return np.clip(pts, lo, hi).reshape(m, 2 * k)


def _collision_free(curve: FloatArray, exact: ObstacleSet) -> bool:
    return len(exact) == 0 or bool(min_pseudo_distance(curve, exact).min() >= 0)


def _path_cost(
    curves: FloatArray, cmap: ClearanceMap, prm: GlobalPlannerParams, forgive: NDArray[np.bool_] | None
) -> FloatArray:
    """Fitness of (N, S, 2) sampled curves, (N,)."""
    d = np.diff(curves, axis=1)  # (N, S-1, 2)
    seg = np.hypot(d[..., 0], d[..., 1])
    h = cmap.lookup(curves[:, :-1] + 0.5 * d)
    if forgive is not None:
        h = np.where(forgive[1:], cmap.cap, h)
    collision = (seg * np.clip(-h, 0.0, None) + seg * (h < 0)).sum(axis=1)
    proximity = (seg * np.clip(prm.proximity_threshold - h, 0.0, None)).sum(axis=1)
    heading = np.arctan2(d[..., 1], d[..., 0])
    dh = np.abs((np.diff(heading, axis=1) + np.pi) % (2 * np.pi) - np.pi)
    turn = dh.sum(axis=1)
    sharp = np.clip(dh - prm.max_curvature * 0.5 * (seg[:, 1:] + seg[:, :-1]), 0.0, None).sum(axis=1)
    return (
        seg.sum(axis=1)
        + prm.w_collision * collision
        + prm.w_turn * turn
        + prm.w_curvature * sharp
        + prm.w_proximity * proximity
    )
