"""The simulated world: true obstacle geometry, the robot's drive physics, collision and sensing queries.

Frame: the world (map) frame of REP-105, REP-103 axes: x right, y up (the field's lower-left corner
is the origin), yaw counter-clockwise from +x; metres, seconds, radians; wheel speeds are rim
speeds [m/s] ordered [left, right].

This object is shared by the closed-loop benchmark and the sensor twins (ultrasonic, camera, CAN
motors); the query methods below are their stable interface. The robot in it is the twin's
`RobotTruth` (the description's numbers, changed by the scenario's [truth] override).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray

from firmware_sim.truth import RobotTruth

from .covering import cover_polygon
from .geometry import (
    Shape,
    box_segments,
    footprint_corners,
    point_to_rectangle_distance,
    polygon_centroid,
    ray_circle_hits,
    ray_segment_hits,
)
from .motion import centre_at
from .physics import DriveState, PhysicsParams
from .primitives import Primitives, wall_primitives
from .scenario import CircleSpec, PolygonSpec, Scenario, ScenarioError, SuperquadricSpec

FloatArray = NDArray[np.float64]

EXACT_CLEARANCE_BELOW = 0.5  # [m] min_clearance is exact below this; contact is never missed


@lru_cache(maxsize=256)
def _cached_cover(local_vertices: tuple[tuple[float, float], ...], tolerance: float) -> tuple[FloatArray, FloatArray]:
    return cover_polygon(shapely.Polygon(local_vertices), tolerance)


class World:
    """A scenario brought to life: obstacles (moving ones in closed form), the robot, collisions.

    scenario: the validated scenario; seed: seeds every random process (disturbance, slip, encoder
    noise); robot: the simulated robot (default: robotd's default description with the scenario's
    [truth] override); physics: overrides scenario.physics. Raises ScenarioError when the robot's footprint touches something at the start.
    """

    def __init__(
        self,
        scenario: Scenario,
        seed: int = 0,
        robot: RobotTruth | None = None,
        physics: PhysicsParams | None = None,
    ) -> None:
        self.scenario = scenario
        self.robot = robot or RobotTruth.from_description(None, scenario.truth)
        self.physics = physics or scenario.physics
        self.width = float(scenario.world.width)
        self.height = float(scenario.world.height)
        self._build_obstacles(scenario)
        drive_seq, encoder_seq = np.random.SeedSequence(seed).spawn(2)
        start = np.array([scenario.start.x, scenario.start.y, scenario.start.yaw], dtype=float)
        self._drive = DriveState(start, self.robot, self.physics, np.random.default_rng(drive_seq))
        self._encoder_rng = np.random.default_rng(encoder_seq)
        self._time = 0.0
        self.rejected_steps = 0  # step() calls with a bad dt or set-point (counted, not raised)
        self.collision_time: float | None = None
        first = self.clearance()
        if first <= 0.0:
            raise ScenarioError(
                f"scenario '{scenario.name}': start: the robot's footprint at {start.tolist()} touches "
                "an obstacle or leaves the world"
            )
        self._min_clearance = first
        self._next_check = 0.0
        self._speed_bound = self._closing_speed_bound()

    def _closing_speed_bound(self) -> float:
        """Fastest any footprint point can close on any obstacle [m/s]: wheels at 1.5x the motor
        limit (disturbance headroom) turning the far corner, plus the fastest obstacle."""
        wheel = 1.5 * self.physics.wheel_speed_max
        corner = wheel * (1.0 + 2.0 * self.robot.circumscribed_radius / self.robot.track_width)
        return corner + float(np.max(np.hypot(self._vel0[:, 0], self._vel0[:, 1]), initial=0.0))

    def add_obstacle(self, spec: CircleSpec | SuperquadricSpec | PolygonSpec) -> None:
        """Put one more obstacle into the world now, for every sensor twin and the physics (an
        obstacle that appears mid-run: the reaction benchmark's disc). A moving one moves as if
        it had from t = 0, like every scenario obstacle."""
        self.scenario = self.scenario.model_copy(update={"obstacles": [*self.scenario.obstacles, spec]})
        self._build_obstacles(self.scenario)
        self._speed_bound = self._closing_speed_bound()
        self._next_check = self._time  # the skip-ahead bound assumed the old obstacles

    # ------------------------------------------------------------------ construction
    def _build_obstacles(self, scenario: Scenario) -> None:
        shapes: list[Shape] = []
        refs, vels, boxes, heights = [], [], [], []
        covers: dict[int, tuple[FloatArray, FloatArray]] = {}
        for i, spec in enumerate(scenario.obstacles):
            if isinstance(spec, CircleSpec):
                shapes.append(Shape.circle(spec.radius))
                refs.append(spec.center)
            elif isinstance(spec, SuperquadricSpec):
                shapes.append(Shape.superquadric(spec.semi_axes, spec.exponents, spec.yaw))
                refs.append(spec.center)
            elif isinstance(spec, PolygonSpec):
                verts = np.asarray(spec.vertices, dtype=float)
                ref = polygon_centroid(verts)
                shape = Shape.polygon(verts - ref)
                shapes.append(shape)
                refs.append(tuple(ref))
                key = tuple(map(tuple, np.round(shape.local_outline, 12).tolist()))
                covers[i] = _cached_cover(key, float(scenario.polygon_cover_tolerance))
            else:  # pragma: no cover - the scenario model admits only the three shapes
                raise ScenarioError(f"obstacles[{i}]: unknown shape {spec!r}")
            vels.append(spec.velocity)
            boxes.append(None if spec.bounce is None else np.asarray(spec.bounce, dtype=float))
            heights.append(spec.height)
        self._shapes = shapes
        self._ref0 = np.asarray(refs, dtype=float).reshape(-1, 2)
        self._vel0 = np.asarray(vels, dtype=float).reshape(-1, 2)
        self._boxes = boxes
        self._heights = np.asarray(heights, dtype=float)
        self._moving = np.hypot(self._vel0[:, 0], self._vel0[:, 1]) > 0.0
        self._is_circle = np.array([s.kind == "circle" for s in shapes], dtype=bool)
        self._radius = np.array([s.radius for s in shapes], dtype=float)
        self._bound = np.array([s.bounding_radius for s in shapes], dtype=float)
        self._anchor = np.array([s.local_outline[0] for s in shapes], dtype=float).reshape(-1, 2)
        self._covers = covers
        self._walls = wall_primitives(self.width, self.height)

    # ------------------------------------------------------------------ state
    @property
    def time(self) -> float:
        """Simulated time since the start [s]."""
        return self._time

    @property
    def robot_pose(self) -> FloatArray:
        """True pose (3,): x [m], y [m], yaw [rad] in the world frame."""
        return self._drive.pose.copy()

    @property
    def wheel_speeds(self) -> FloatArray:
        """Realised rim speeds (2,) [left, right] [m/s] (true, no encoder noise)."""
        return self._drive.wheel_speeds.copy()

    @property
    def wheel_angles(self) -> FloatArray:
        """Cumulative rim angles (2,) [left, right] [rad] since the start (what the encoders count)."""
        return self._drive.wheel_angles.copy()

    @property
    def distance_travelled(self) -> float:
        """Path length driven by the pose so far [m] (integrated at the physics step)."""
        return self._drive.distance_travelled

    @property
    def collided(self) -> bool:
        """True once the footprint has touched an obstacle or the border (latched)."""
        return self.collision_time is not None

    @property
    def min_clearance(self) -> float:
        """Smallest footprint clearance over the physics steps so far [m] (0 on contact).

        Exact whenever it is below EXACT_CLEARANCE_BELOW (0.5 m): farther away, substeps on which
        nothing can come that close are not evaluated, so a larger value may be slightly high.
        """
        return self._min_clearance

    @property
    def obstacle_count(self) -> int:
        return len(self._shapes)

    @property
    def obstacle_kinds(self) -> list[str]:
        """Shape of each obstacle, in scenario order: "circle" | "superquadric" | "polygon"."""
        return [s.kind for s in self._shapes]

    def obstacle_height(self, i: int) -> float:
        """Height of obstacle i [m] (scenario key `height`, default 0.5)."""
        return float(self._heights[i])

    @property
    def obstacle_heights(self) -> FloatArray:
        """(K,) heights of all obstacles [m]."""
        return self._heights.copy()

    def encoder_speeds(self) -> FloatArray:
        """Rim speeds (2,) [m/s] as the encoders report them (physics.encoder_noise_std added)."""
        return self._drive.encoder_speeds(self._encoder_rng)

    def goal_distance(self) -> float:
        """True distance from the pose to the scenario's goal [m]."""
        p = self._drive.pose
        return math.hypot(p[0] - self.scenario.goal.x, p[1] - self.scenario.goal.y)

    def footprint(self) -> FloatArray:
        """Corners (4, 2) [m] of the robot's rectangle at the current pose."""
        return footprint_corners(self._drive.pose, self.robot.length, self.robot.width)

    # ------------------------------------------------------------------ obstacles in time
    def obstacle_states(self, t: float | None = None) -> tuple[FloatArray, FloatArray]:
        """Reference points (K, 2) [m] and velocities (K, 2) [m/s] of all obstacles at time t (default now)."""
        t = self._time if t is None else float(t)
        refs = self._ref0.copy()
        vels = np.zeros_like(self._vel0)
        for i in np.flatnonzero(self._moving):
            refs[i], vels[i] = centre_at(self._ref0[i], self._vel0[i], t, self._boxes[i])
        return refs, vels

    def outlines(self) -> list[FloatArray]:
        """Closed outline (M + 1, 2) [m] of every obstacle now, scenario order; last row = first row.

        Circles as a 64-gon, superquadrics as a 256-gon on the true curve, polygons exactly.
        """
        refs, _ = self.obstacle_states()
        return [s.outline_at(r) for s, r in zip(self._shapes, refs, strict=True)]

    def ideal_obstacles(self, include_walls: bool = True) -> Primitives:
        """The obstacles as analytic primitives, at the current time, with current velocities.

        Circles and superquadrics as given; each polygon as covering circles (union contains the
        polygon, reaching at most scenario.polygon_cover_tolerance beyond it). include_walls adds
        the border as four superquadric slabs (see wall_obstacles). Centres are at the current
        time, so the set is "at t = 0" of an observation taken now.
        """
        refs, vels = self.obstacle_states()
        parts: list[Primitives] = []
        for i, shape in enumerate(self._shapes):
            if shape.kind == "circle":
                parts.append(Primitives.circles(refs[i : i + 1], shape.radius, vels[i : i + 1]))
            elif shape.kind == "superquadric":
                parts.append(
                    Primitives.superquadrics(refs[i : i + 1], shape.semi_axes, shape.exponents, shape.yaw, vels[i : i + 1])
                )
            else:
                centres, radii = self._covers[i]
                parts.append(Primitives.circles(centres + refs[i], radii, np.repeat(vels[i : i + 1], len(radii), 0)))
        if include_walls:
            parts.append(self._walls)
        return Primitives.concat(parts)

    # ------------------------------------------------------------------ collision and clearance
    def obstacle_clearances(self, pose: ArrayLike | None = None, t: float | None = None) -> FloatArray:
        """(K,) distance [m] from the footprint at pose (default: now) to each obstacle at time t.

        Exact for the obstacles that can be the nearest; the others get a lower bound (their true
        distance is at least that, and more than the nearest one's). 0 means contact.
        """
        p = self._drive.pose if pose is None else np.asarray(pose, dtype=float)
        k = len(self._shapes)
        if k == 0:
            return np.zeros(0)
        refs, _ = self.obstacle_states(t)
        centre_dist = np.hypot(refs[:, 0] - p[0], refs[:, 1] - p[1])
        lower = centre_dist - self._bound - self.robot.circumscribed_radius
        anchors = refs + self._anchor
        upper = np.hypot(anchors[:, 0] - p[0], anchors[:, 1] - p[1])
        out = np.maximum(lower, 0.0)
        near = lower <= upper.min()
        circles = near & self._is_circle
        if circles.any():
            d = point_to_rectangle_distance(refs[circles], p, self.robot.length, self.robot.width)
            out[circles] = np.maximum(d - self._radius[circles], 0.0)
        others = np.flatnonzero(near & ~self._is_circle)
        if others.size:
            corners = footprint_corners(p, self.robot.length, self.robot.width)
            local = corners[None, :, :] - refs[others, None, :]  # footprint in each obstacle's frame
            rects = shapely.polygons(local)
            geoms = np.array([self._shapes[i].local_geometry for i in others], dtype=object)
            out[others] = shapely.distance(rects, geoms)
        return out

    def wall_clearance(self, pose: ArrayLike | None = None) -> float:
        """Distance [m] from the footprint to the border, 0 when any corner touches or leaves it."""
        p = self._drive.pose if pose is None else np.asarray(pose, dtype=float)
        c = footprint_corners(p, self.robot.length, self.robot.width)
        d = min(c[:, 0].min(), (self.width - c[:, 0]).min(), c[:, 1].min(), (self.height - c[:, 1]).min())
        return max(float(d), 0.0)

    def clearance(self, pose: ArrayLike | None = None, t: float | None = None) -> float:
        """Footprint to true geometry incl. the border [m] at pose (default now) and time t; 0 on contact."""
        obs = self.obstacle_clearances(pose, t)
        return min(self.wall_clearance(pose), float(obs.min()) if obs.size else math.inf)

    # ------------------------------------------------------------------ sensing
    def raycast(self, origins: ArrayLike, angles: ArrayLike, max_range: float) -> FloatArray:
        """Range (N,) [m] along each ray to the first obstacle outline or border wall at the current time.

        origins: (N, 2) [m] world frame; angles: (N,) world-frame bearings [rad] (CCW from +x);
        max_range [m]. inf where nothing lies within max_range; 0 for an origin inside an obstacle or
        outside the world.
        """
        o = np.asarray(origins, dtype=float).reshape(-1, 2)
        a = np.asarray(angles, dtype=float).reshape(-1)
        if a.shape[0] != o.shape[0]:
            raise ValueError(f"raycast: {o.shape[0]} origins but {a.shape[0]} angles")
        d = np.stack([np.cos(a), np.sin(a)], axis=1)
        wa, wb = box_segments(self.width, self.height)
        best = ray_segment_hits(o, d, wa, wb)
        refs, _ = self.obstacle_states()
        if len(self._shapes):
            gap = np.hypot(refs[None, :, 0] - o[:, None, 0], refs[None, :, 1] - o[:, None, 1]) - self._bound
            reachable = (gap <= max_range).any(axis=0)
            circles = reachable & self._is_circle
            if circles.any():
                best = np.minimum(best, ray_circle_hits(o, d, refs[circles], self._radius[circles]))
            others = np.flatnonzero(reachable & ~self._is_circle)
            if others.size:
                outlines = [self._shapes[i].local_outline + refs[i] for i in others]
                seg_a = np.vstack(outlines)
                seg_b = np.vstack([np.roll(ol, -1, axis=0) for ol in outlines])
                best = np.minimum(best, ray_segment_hits(o, d, seg_a, seg_b))
                for i in others:
                    inside = shapely.contains_xy(self._shapes[i].local_geometry, o[:, 0] - refs[i, 0], o[:, 1] - refs[i, 1])
                    best[inside] = 0.0
        outside = (o[:, 0] < 0) | (o[:, 0] > self.width) | (o[:, 1] < 0) | (o[:, 1] > self.height)
        best[outside] = 0.0
        best[~np.isfinite(o).all(axis=1) | ~np.isfinite(a)] = np.inf
        return np.where(best <= max_range, best, np.inf)

    # ------------------------------------------------------------------ physics
    def step(self, dt: float, wheel_setpoints: ArrayLike) -> None:
        """Advance the world by dt [s] holding the rim speed set-points (2,) [left, right] [m/s].

        Integrates at physics.substep (dt is split into equal substeps no longer than that);
        obstacles move; the footprint is checked for contact after every substep. A bad dt
        (non-finite or <= 0) or set-point (not two finite numbers) is counted in rejected_steps
        and the set-points are replaced by zeros (a bad dt: the call does nothing).
        """
        try:
            dt = float(dt)
        except (TypeError, ValueError):
            dt = math.nan
        if not math.isfinite(dt) or dt <= 0.0:
            self.rejected_steps += 1
            return
        u = np.asarray(wheel_setpoints, dtype=float) if _is_pair(wheel_setpoints) else None
        if u is None or not np.all(np.isfinite(u)):
            self.rejected_steps += 1
            u = np.zeros(2)
        n = max(1, math.ceil(dt / self.physics.substep - 1e-9))
        h = dt / n
        for _ in range(n):
            self._drive.substep(u, h)
            self._time += h
            if self._time < self._next_check:
                continue
            c = self.clearance()
            if c < self._min_clearance:
                self._min_clearance = c
            if c <= 0.0 and self.collision_time is None:
                self.collision_time = self._time
            # nothing can come closer than c - speed_bound * elapsed: skip exact checks while far
            self._next_check = self._time + max(0.0, c - EXACT_CLEARANCE_BELOW) / self._speed_bound


def _is_pair(value: ArrayLike) -> bool:
    try:
        return np.asarray(value, dtype=float).shape == (2,)
    except (TypeError, ValueError):
        return False
