"""The perception pipeline: ultrasonic ranges + camera floor points -> the planner's obstacles.

One `PerceptionPipeline.update()` per control cycle (pure computation, no I/O):

1. Ultrasonic ranges become arcs of points at the measured range across each beam
   (`robotd.perception.ultrasonic`). An arc that a camera point already accounts for (a camera
   point at that range inside that cone) is dropped: the camera locates the same obstacle far
   better than an arc as wide as the beam.
2. The camera's floor points are clustered and fitted with circles
   (`robotd.perception.clustering.fit_circles`: minimum enclosing circles, non-convex clusters
   split, the arc fit from the camera's viewpoint), without any margin. The remaining arcs are
   cut into sub-arcs covered by circles of at most `ultrasonic_max_circle_radius`, in closed form
   (`arc_circles`), so that the cover hugs the arc instead of bulging into the cone the echo
   showed to be empty (the enclosing circle of a whole 30-degree arc at 2 m reaches half a metre
   towards the sensor), and without the cost of clustering points whose shape is known.
3. The circles go to the `ObstacleTracker` with what the sensors could see this cycle: the floor
   polygon the camera saw free, and the inside of every ultrasonic cone short of its echo.
   Circles fitted to arcs, and the pieces of a camera cluster that had to be split (a wall, an
   L), update their track's position but not its velocity: an arc slides along a wall with the
   robot, and where a piece of a split cluster falls depends on the split, not on any motion.
4. Camera clusters of static structure (walls, what touches them, a settled desk: `_structure`)
   also go to the `WallMap` (`robotd.perception.wall_map`), a persistent grid carved by the floor
   the camera sees free; their tracks are then reported only while they move.
5. The tracker's confirmed tracks come out as `ObstacleSet` circles with the safety margin added
   (by the tracker) and velocities where they are significant, followed by the wall map's thin
   rectangles (margin added too).

Frames and units: the robot pose and every point are in the world (map/odom) frame of REP-105,
metres and radians; times in seconds on any monotonic clock.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray
from pydantic import BaseModel, ConfigDict, Field

from robotd.description import UltrasonicMount
from robotd.planning.obstacles import ObstacleSet

from .clustering import cluster_labels, fit_known_radius, is_round
from .clustering import fit_circles as default_fit_circles
from .tracker import ObstacleTracker, TrackerParams
from .ultrasonic import (
    UltrasonicArray,
    arc_circles,
    arcs_explained,
    beam_free_by_sensor,
    beam_points,
    camera_disagreement,
    centres_in_cones,
    explaining_circles,
)
from .wall_map import WallMap, WallMapParams

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
CircleFitter = Callable[..., tuple[FloatArray, FloatArray]]
"""fit_circles(points (N,2), *, cluster_distance, max_circle_radius[, viewpoint]) -> (centres (K,2), radii (K,))."""


class CameraDetectionLike(Protocol):
    """What the pipeline reads from robotd.perception.camera_obstacles.CameraDetection."""

    @property
    def points(self) -> FloatArray: ...
    @property
    def visible(self) -> FloatArray: ...
    @property
    def camera_xy(self) -> FloatArray: ...
    @property
    def reason(self) -> str: ...
    @property
    def edge(self) -> NDArray[np.bool_]: ...


class PerceptionParams(BaseModel):
    """The daemon's [perception] section (every number finite: inf / NaN are config errors)."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    points_per_beam: int = Field(9, ge=1, le=64, description="points on each ultrasonic arc")
    free_space_margin: float = Field(
        0.15, ge=0, le=2, description="free space ends this much short of an echo / a view's edge [m]"
    )
    camera_explains_tolerance: float = Field(
        0.15, ge=0, le=2, description="an arc with a camera point within this of it is dropped [m]"
    )
    cluster_distance: float = Field(0.3, gt=0, le=5, description="points closer than this are one cluster [m]")
    max_circle_radius: float = Field(
        0.8, gt=0, le=10, description="larger camera clusters are split into several circles [m]"
    )
    ultrasonic_max_circle_radius: float = Field(
        0.2, gt=0, le=5, description="circles covering ultrasonic arcs are at most this big [m]"
    )
    safety_margin: float = Field(
        0.0,
        ge=0,
        le=2,
        description="extra radius for sensor noise [m]; the paper's 10-20 % margin is already added by the "
        "planner (RobotParams.safety_margin inflates every obstacle), so the default adds nothing more",
    )
    far_clear_sources: int = Field(
        2,
        ge=1,
        le=8,
        description="'nothing in range' shows a tracked obstacle's place free only where this many ultrasonic "
        "cones agree (or the camera saw it free): one stuck 'far' sensor must not erase obstacles",
    )
    camera_disagree_cycles: int = Field(
        3, ge=1, le=100, description="camera cycles in a row in which a sensor missed what the camera saw "
        "before the sensor is doubted",
    )
    camera_disagree_tolerance: float = Field(
        0.3, ge=0, le=4, description="a camera point this much closer than a sensor's answer is a miss [m]"
    )
    track_disagree_cycles: int = Field(
        5, ge=1, le=100, description="cycles in a row in which a sensor answered farther than a still obstacle the "
        "camera located in its cone (its track, moved by odometry into the sensor's frame) before it is doubted",
    )
    track_located_max_age: float = Field(
        3.0, gt=0, le=30, description="a track counts as located for that check this long after the camera last "
        "placed it [s] (the camera does not see the floor right in front of the robot)",
    )
    range_rate_samples: int = Field(
        5, ge=2, le=50, description="echoes of one sensor in a row for a range-rate (velocity) estimate"
    )
    range_rate_min_speed: float = Field(
        0.1, ge=0, le=5, description="a motion-compensated range rate below this is a static surface [m/s]"
    )
    range_rate_max_step: float = Field(
        0.3, gt=0, le=4, description="an echo that moves more than this between readings starts a new history [m]"
    )
    range_rate_max_turn: float = Field(
        0.05, gt=0, le=math.pi, description="a sensor that turned more than this since the first echo of its history "
        "starts a new one [rad]: turning sweeps the cone over a surface, whose range then changes without motion",
    )
    piece_fit_tolerance: float = Field(
        0.03, gt=0, le=1, description="a camera piece (a cluster cut by the image's edge) of a moving track places its "
        "centre when the track's circle fits the piece's points inside the image to this RMS [m]",
    )
    piece_fit_min_points: int = Field(5, ge=3, le=1000, description="... and it has at least this many of them")
    tracker: TrackerParams = TrackerParams()
    walls: WallMapParams = WallMapParams()


@dataclass
class PerceptionFrame:
    """What one update saw and produced (for telemetry, figures and tests); world frame [m]."""

    t: float
    ultrasonic_ranges: FloatArray
    ultrasonic_points: FloatArray
    dropped_arcs: BoolArray
    camera_points: FloatArray
    centres: FloatArray
    radii: FloatArray
    observe_velocity: BoolArray
    obstacles: ObstacleSet
    compute_ms: float = 0.0
    notes: list[str] = field(default_factory=list)
    camera_circles: int = 0  # the first this many of centres / radii are the camera's


class PerceptionPipeline:
    """Ultrasonic + camera -> tracked obstacles. See the module docstring for the steps.

    sensors: the ultrasonic sensors' configs (mount poses, cones, limits); fit_circles: the circle fitter (default: robotd.perception.clustering's).
    `stats` counts rejected input by reason; `last` is the latest `PerceptionFrame`; `doubts`
    names the ultrasonic sensors the camera contradicts (sensor name -> reason), for their health.
    """

    def __init__(
        self,
        params: PerceptionParams | None = None,
        sensors: Sequence[UltrasonicMount] = (),
        fit_circles: CircleFitter | None = None,
    ) -> None:
        self.params = params or PerceptionParams()
        self.array = UltrasonicArray.from_configs(list(sensors))
        self.tracker = ObstacleTracker(self.params.tracker, safety_margin=self.params.safety_margin)
        self.walls = WallMap(self.params.walls, safety_margin=self.params.safety_margin)
        self.fit_circles: CircleFitter = fit_circles or default_fit_circles
        self.stats: Counter[str] = Counter()
        self.last: PerceptionFrame | None = None
        self.doubts: dict[str, str] = {}
        self._disagree = np.zeros(len(self.array), dtype=np.int64)  # camera cycles in a row with a miss
        self._track_disagree = np.zeros(len(self.array), dtype=np.int64)  # cycles in a row with a missed track
        self._track_miss_at = np.full(len(self.array), np.inf)
        self._echo_hist: list[list[tuple[float, float, float, float, float]]] = [[] for _ in range(len(self.array))]

    def reset(self) -> None:
        self.tracker.reset()
        self.walls.reset()
        self.last = None

    def update(
        self,
        t: float,
        pose: ArrayLike,
        ultrasonic_readings: Mapping[str, float] | None,
        camera_points: ArrayLike | None = None,
        *,
        camera_visible: ArrayLike | None = None,
        camera_viewpoint: ArrayLike | None = None,
        camera_edge: ArrayLike | None = None,
    ) -> ObstacleSet:
        """One cycle. t [s]; pose (3,) x, y, yaw of base_link in the world frame;
        ultrasonic_readings: sensor name -> range [m] (inf: nothing within max_range; nan or
        missing: no information), as `UltrasonicDriver.ranges()` gives; camera_points (M, 2): the
        camera's floor contacts in the world frame, None when the camera is down or stale;
        camera_visible (V, 2): polygon of the floor the camera saw free, world frame (None: no
        camera visibility this cycle); camera_viewpoint (2,): the camera's floor point in the
        world frame, which lets fit_circles fit arcs of round obstacles; camera_edge (M,) bool:
        the point is at the edge of the camera's view (its obstacle may go on beyond it: the
        circles of such a cluster are partial, see ObstacleTracker.update). Returns the tracked
        obstacles (margin added)."""
        start = time.perf_counter()
        p = self.params
        notes: list[str] = []
        pose_arr = self._pose(pose)
        ranges, unknown = self.array.ranges_from(ultrasonic_readings or {})
        if unknown:
            self.stats["unknown_sensor"] += len(unknown)
            notes.append(f"unknown ultrasonic sensors {sorted(map(str, unknown))}")
        edge = self._edge_of(camera_points, camera_edge)
        cam = self._points(camera_points, "camera_points")
        if pose_arr is None:
            # without a pose nothing can be placed in the world: coast on the tracks
            notes.append("bad pose: tracks coast")
            obstacles = self.tracker.update(t, np.zeros((0, 2)), np.zeros(0))
            self._record(t, ranges, np.zeros((0, 2)), np.zeros(len(self.array), bool), cam, np.zeros((0, 2)),
                         np.zeros(0), np.zeros(0, bool), obstacles, start, notes)
            return obstacles

        us_points, us_sensor = beam_points(self.array, ranges, pose_arr, p.points_per_beam)
        dropped = np.zeros(len(self.array), dtype=bool)
        if cam is not None and cam.shape[0] and us_points.shape[0]:
            dropped = arcs_explained(self.array, ranges, pose_arr, cam, p.camera_explains_tolerance)
        # an echo a still track can have caused is that track seen again, not a new arc as wide
        # as the cone (docs/perception.md); an approaching echo (a range rate) keeps its arc
        rates = self._range_rates(t, ranges, pose_arr)
        ids, still_c, still_r = self.tracker.still_tracks()
        wall_c, wall_r = self._walls_near(pose_arr)
        which = explaining_circles(self.array, np.where(np.isfinite(rates), np.nan, ranges), pose_arr,
                                   np.concatenate([still_c, wall_c]), np.concatenate([still_r, wall_r]),
                                   p.camera_explains_tolerance, p.free_space_margin)
        by_tracks = (which >= 0) & (which < ids.shape[0])
        by_walls = which >= ids.shape[0]
        self.stats["arcs_explained_by_tracks"] += int((by_tracks & ~dropped).sum())
        self.stats["arcs_explained_by_walls"] += int((by_walls & ~dropped).sum())
        dropped |= by_tracks | by_walls
        refreshed = ids[which[by_tracks]]
        us_points = us_points[~dropped[us_sensor]]
        us_centres, us_radii, us_circle_sensor = arc_circles(self.array, ranges, pose_arr, p.ultrasonic_max_circle_radius)
        keep = ~dropped[us_circle_sensor]
        us_centres, us_radii = us_centres[keep], us_radii[keep]
        cam_centres, cam_radii = (
            (np.zeros((0, 2)), np.zeros(0)) if cam is None else self._fit(cam, p.max_circle_radius, camera_viewpoint)
        )
        centres = np.concatenate([cam_centres, us_centres])
        radii = np.concatenate([cam_radii, us_radii])
        hints = self._hints(rates, ranges, pose_arr, centres, radii)
        observe_velocity = np.zeros(radii.shape[0], dtype=bool)
        located = np.zeros(radii.shape[0], dtype=bool)
        located[: cam_radii.shape[0]] = True  # a camera circle places the obstacle; an arc only bounds it
        partial = np.zeros(radii.shape[0], dtype=bool)
        wall = np.zeros(radii.shape[0], dtype=bool)  # camera circles of what the wall map keeps
        if cam is not None:
            whole, owner, labels = self._whole_clusters(cam, cam_centres)
            # only a whole cluster (one circle) cut by the view's edge is a partial view of one
            # obstacle; the pieces of a split cluster (a wall, which nearly always runs out of the
            # picture) keep their position-only update, or their tracks would only ever grow
            cut = self._cut_clusters(edge, labels, owner, cam_centres) & whole
            if edge is not None:
                cut &= ~self._place_pieces(t, cam[~edge], labels[~edge], owner, cut, cam_centres, cam_radii)
                centres[: cam_radii.shape[0]], radii[: cam_radii.shape[0]] = cam_centres, cam_radii
            partial[: cam_radii.shape[0]] = cut
            observe_velocity[: cam_radii.shape[0]] = whole & ~cut
            hints[: cam_radii.shape[0]] = _share_within(hints[: cam_radii.shape[0]], owner)
            if p.walls.enabled:
                mapped = self._structure(t, cam, labels, owner, whole, cut, camera_viewpoint, cam_centres, cam_radii) & ~np.isfinite(
                    hints[: cam_radii.shape[0]]).all(axis=1)  # an approaching echo: it moves
                wall[: cam_radii.shape[0]] = mapped
                # where a structure's circle falls depends on the view, not on any motion
                observe_velocity[: cam_radii.shape[0]] &= ~mapped
                self.walls.update(cam[np.isin(labels, owner[mapped])], camera_visible)
        visible = self._visibility(ranges, pose_arr, camera_visible if cam is not None else None)
        obstacles = self.tracker.update(t, centres, radii, visible, observe_velocity, hints, located, partial, refreshed,
                                        mapped=wall)
        if p.walls.enabled:
            if p.tracker.mapped_is_static and self.tracker.settle_on(self.walls.on_walls):
                obstacles = self.tracker.obstacles()
            obstacles = ObstacleSet.concat([obstacles, self.walls.obstacles()])
        self._cross_check(ranges, pose_arr, cam)
        self._record(t, ranges, us_points, dropped, cam, centres, radii, observe_velocity, obstacles, start, notes)
        if self.last is not None:
            self.last.camera_circles = int(cam_radii.shape[0])
        return obstacles

    def update_with_detection(
        self,
        t: float,
        pose: ArrayLike,
        ultrasonic_readings: Mapping[str, float] | None,
        camera: CameraDetectionLike | None,
    ) -> ObstacleSet:
        """`update()` from a camera detection (robotd.perception.camera_obstacles.CameraDetection:
        points, visible, camera_xy, reason); a detection with a reason (a rejected frame) or None
        counts as no camera this cycle."""
        if camera is None or camera.reason:
            if camera is not None:
                self.stats["camera_rejected"] += 1
            return self.update(t, pose, ultrasonic_readings, None)
        return self.update(
            t, pose, ultrasonic_readings, camera.points, camera_visible=camera.visible, camera_viewpoint=camera.camera_xy,
            camera_edge=getattr(camera, "edge", None),
        )

    # ---------------------------------------------------------------- steps
    def _pose(self, pose: ArrayLike) -> FloatArray | None:
        try:
            arr = np.asarray(pose, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            arr = np.zeros(0)
        if arr.size < 3 or not np.isfinite(arr[:3]).all():
            self.stats["bad_pose"] += 1
            return None
        return arr[:3]

    def _points(self, points: ArrayLike | None, what: str) -> FloatArray | None:
        if points is None:
            return None
        try:
            arr = np.asarray(points, dtype=float).reshape(-1, 2)
        except (TypeError, ValueError):
            self.stats[f"bad_{what}"] += 1
            return np.zeros((0, 2))
        good = np.isfinite(arr).all(axis=1)
        if not good.all():
            self.stats[f"dropped_{what}"] += int((~good).sum())
            arr = arr[good]
        return arr

    def _fit(
        self, points: FloatArray, max_radius: float, viewpoint: ArrayLike | None
    ) -> tuple[FloatArray, FloatArray]:
        if points.shape[0] == 0:
            return np.zeros((0, 2)), np.zeros(0)
        kw: dict[str, object] = {"cluster_distance": self.params.cluster_distance, "max_circle_radius": max_radius}
        if viewpoint is not None:
            vp = np.asarray(viewpoint, dtype=float).reshape(-1)
            if vp.size == 2 and np.isfinite(vp).all():
                kw["viewpoint"] = vp
            else:
                self.stats["bad_camera_viewpoint"] += 1
        centres, radii = self.fit_circles(points, **kw)
        return np.asarray(centres, dtype=float).reshape(-1, 2), np.asarray(radii, dtype=float).reshape(-1)

    def _walls_near(self, pose: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The wall map's occupied cells within the ultrasonic sensors' reach of the robot, as circles
        (centres (C, 2) [m], radii (C,) [m]: a cell's half diagonal) that can explain an echo."""
        if not self.params.walls.enabled or len(self.walls) == 0 or len(self.array) == 0:
            return np.zeros((0, 2)), np.zeros(0)
        cells = self.walls.occupied_cells()
        reach = float(np.max(self.array.max_range)) + 0.5
        cells = cells[np.hypot(cells[:, 0] - pose[0], cells[:, 1] - pose[1]) <= reach]
        return cells, np.full(cells.shape[0], self.params.walls.resolution / math.sqrt(2.0))

    def _whole_clusters(
        self, points: FloatArray, centres: FloatArray
    ) -> tuple[BoolArray, NDArray[np.intp], NDArray[np.int64]]:
        """(K,) True for circles that are a whole cluster of the points, False for the pieces of a
        cluster that fit_circles split (a wall, an L): where a piece's centre falls along the
        structure depends on the split, not on any motion, so it gives no velocity. Also (K,)
        the cluster of each circle and (N,) the cluster of each point."""
        labels = cluster_labels(points, self.params.cluster_distance) if points.shape[0] else np.zeros(0, np.int64)
        if centres.shape[0] == 0 or points.shape[0] == 0:
            return np.zeros(centres.shape[0], dtype=bool), np.zeros(centres.shape[0], dtype=np.intp), labels
        d2 = ((points[None, :, :] - centres[:, None, :]) ** 2).sum(axis=-1)
        owner = np.asarray(labels[np.argmin(d2, axis=1)], dtype=np.intp)
        return np.bincount(owner, minlength=int(labels.max()) + 1)[owner] == 1, owner, labels

    def _structure(
        self, t: float, points: FloatArray, labels: NDArray[np.int64], owner: NDArray[np.intp], whole: BoolArray,
        cut: BoolArray, viewpoint: ArrayLike | None, centres: FloatArray, radii: FloatArray,
    ) -> BoolArray:
        """(K,) True for the camera circles whose cluster is static structure for the wall map: split
        by fit_circles (a wall, a shelf row), or whole and touching the mapped structure (a door's jamb,
        a wall's end, a corner: `WallMapParams.touch_fraction` of its points in or next to occupied
        cells, or `absorb_cells` occupied cells inside its circle (centres (K, 2), radii (K,) [m])),
        unless it is a moving obstacle's (a round near side, `is_round`, or a piece cut by the image's
        edge, whose points lie on a moving track's circle: mean distance within cover_tolerance).
        Whole clusters in the open stay the tracker's (a box crossing the field is not round either)
        until their track has stood still since it was first seen for `settle_time` (a desk, a
        cabinet) and they are not round."""
        wp = self.params.walls
        out = np.zeros(owner.shape[0], dtype=bool)
        vp = None if viewpoint is None else np.asarray(viewpoint, dtype=float).reshape(-1)
        vp = vp if vp is not None and vp.size == 2 and np.isfinite(vp).all() else None
        track_c, track_r = self.tracker.moving_tracks(t)
        settled_c = self.tracker.settled_tracks(wp.settle_time)
        for k in np.unique(owner):
            rows = owner == k
            if not whole[rows].all():
                out[rows] = True
                continue
            pts = points[labels == k]
            if (self.walls.on_walls(pts).mean() < wp.touch_fraction
                    and not (self.walls.cells_within(centres[rows], radii[rows]) >= wp.absorb_cells).any()):
                settled = settled_c.shape[0] > 0 and bool((np.hypot(
                    centres[rows][:, None, 0] - settled_c[None, :, 0], centres[rows][:, None, 1] - settled_c[None, :, 1])
                    <= self.tracker.params.gate).any())
                if not settled or vp is None or is_round(pts, vp, self.params.max_circle_radius):
                    continue
            if track_r.shape[0] and (cut[rows].any() or (vp is not None and is_round(pts, vp, self.params.max_circle_radius))):
                gap = np.abs(np.hypot(pts[:, None, 0] - track_c[None, :, 0], pts[:, None, 1] - track_c[None, :, 1])
                             - track_r[None, :]).mean(axis=0)
                if gap.min() <= self.tracker.params.cover_tolerance:
                    continue
            out[rows] = True
        return out

    def _place_pieces(
        self, t: float, points: FloatArray, labels: NDArray[np.int64], owner: NDArray[np.intp], cut: BoolArray,
        centres: FloatArray, radii: FloatArray,
    ) -> BoolArray:
        """Pieces (circles of clusters cut by the view's edge) of moving tracks, placed: the track's
        radius is known, so the piece's points inside the image (on the obstacle's surface; those on
        the image's border are where the view ends) place its centre (`fit_known_radius`), where the
        piece's own circle only bounds it. Such a piece becomes a whole detection at the track's
        radius (centres, radii changed in place), velocity observed too (as position-only updates,
        1 of 10 moving_crossing runs collided, docs/results.md); a moving track seen only in pieces
        would otherwise coast at its velocity's error (0.03 m/s put a crosser 0.2 m off in 7 s).
        points, labels: the camera points off the border and their clusters. (K,) True for the
        pieces placed."""
        placed = np.zeros(radii.shape[0], dtype=bool)
        if not cut.any():
            return placed
        track_c, track_r = self.tracker.moving_tracks(t)
        if track_r.shape[0] == 0:
            return placed
        p, tp = self.params, self.tracker.params
        for i in np.flatnonzero(cut):
            pts = points[labels == owner[i]]
            if pts.shape[0] < p.piece_fit_min_points:
                continue
            gap = np.abs(np.hypot(pts[:, None, 0] - track_c[None, :, 0], pts[:, None, 1] - track_c[None, :, 1])
                         - track_r[None, :]).mean(axis=0)
            j = int(np.argmin(gap))
            if gap[j] > tp.cover_tolerance:
                continue
            c, rms = fit_known_radius(pts, track_c[j], float(track_r[j]))
            if rms <= p.piece_fit_tolerance and float(np.hypot(*(c - track_c[j]))) <= tp.gate:
                centres[i], radii[i], placed[i] = c, track_r[j], True
        self.stats["pieces_placed"] += int(placed.sum())
        return placed

    def _edge_of(self, points: ArrayLike | None, edge: ArrayLike | None) -> BoolArray | None:
        """camera_edge aligned with the finite camera points `_points` keeps (None: unknown)."""
        if points is None or edge is None:
            return None
        try:
            arr = np.asarray(points, dtype=float).reshape(-1, 2)
            e = np.asarray(edge, dtype=bool).reshape(-1)
        except (TypeError, ValueError):
            self.stats["bad_camera_edge"] += 1
            return None
        if e.shape[0] != arr.shape[0]:
            self.stats["bad_camera_edge"] += 1
            return None
        return np.asarray(e[np.isfinite(arr).all(axis=1)], dtype=bool)

    def _cut_clusters(
        self, edge: BoolArray | None, labels: NDArray[np.int64], owner: NDArray[np.intp], centres: FloatArray
    ) -> BoolArray:
        """(K,) True for circles of a cluster with a point at the edge of the camera's view."""
        out = np.zeros(centres.shape[0], dtype=bool)
        if edge is None or centres.shape[0] == 0 or labels.shape[0] == 0 or not edge.any():
            return out
        cut_label = np.zeros(int(labels.max()) + 1, dtype=bool)
        cut_label[labels[edge]] = True
        out = cut_label[owner]
        self.stats["camera_cut_circles"] += int(out.sum())
        return np.asarray(out, dtype=bool)

    def _range_rates(self, t: float, ranges: FloatArray, pose: FloatArray) -> FloatArray:
        """(S,) each sensor's surface velocity along its beam axis [m/s] (negative: approaching),
        nan when unknown or insignificant. For a static surface the range changes by minus the
        sensor's displacement along the beam, so the compensated range c = r + (S - S0) . u stays
        put; its least-squares slope over the last range_rate_samples echoes is the surface's
        own speed along the beam. An arc slides along a wall with the robot, but its range along
        the beam does not move with it: this is the velocity an ultrasonic-only track can have."""
        p = self.params
        poses = self.array.sensor_poses(pose)
        out = np.full(len(self.array), np.nan)
        echo = self.array.echoes(ranges)
        for i in range(len(self.array)):
            hist = self._echo_hist[i]
            if not echo[i]:
                hist.clear()
                continue
            sample = (float(t), float(ranges[i]), float(poses[i, 0]), float(poses[i, 1]), float(poses[i, 2]))
            if hist and (abs(hist[-1][1] - sample[1]) > p.range_rate_max_step or t - hist[-1][0] > 0.5
                         or t <= hist[-1][0]
                         or abs(math.remainder(sample[4] - hist[0][4], math.tau)) > p.range_rate_max_turn):
                hist.clear()
            hist.append(sample)
            del hist[: -p.range_rate_samples]
            if len(hist) < p.range_rate_samples:
                continue
            h = np.asarray(hist)
            u = np.array([math.cos(poses[i, 2]), math.sin(poses[i, 2])])
            comp = h[:, 1] + (h[:, 2:4] - h[0, 2:4]) @ u
            tt = h[:, 0] - h[:, 0].mean()
            slope = float((tt * (comp - comp.mean())).sum() / max((tt * tt).sum(), 1e-12))
            if slope <= -p.range_rate_min_speed:  # approaching only: a wall grazed by the cone's edge
                # keeps its range while the robot drives along it, which reads as receding
                out[i] = slope
                self.stats["range_rate_hints"] += 1
        return out

    def _hints(
        self, rates: FloatArray, ranges: FloatArray, pose: FloatArray, centres: FloatArray, radii: FloatArray
    ) -> FloatArray:
        """(K, 2) velocity hints [m/s] for this cycle's circles: a sensor's approach rate along its
        beam axis goes to every circle (its own arc's, or the camera's where the camera explained
        the arc) that touches the echo: centre inside the cone widened by the circle, and the
        echo's range within the circle's radius + camera_explains_tolerance of the centre's.
        The fastest approach wins where several sensors claim one circle. nan rows: no hint."""
        hints = np.full((radii.shape[0], 2), np.nan)
        moving = np.flatnonzero(np.isfinite(rates))
        if moving.size == 0 or radii.shape[0] == 0:
            return hints
        poses = self.array.sensor_poses(pose)[moving]
        rel = centres[:, None, :] - poses[None, :, :2]  # (K, M, 2)
        rho = np.hypot(rel[..., 0], rel[..., 1])
        bearing = np.arctan2(rel[..., 1], rel[..., 0]) - poses[None, :, 2]
        bearing = (bearing + np.pi) % (2.0 * np.pi) - np.pi
        widen = np.arcsin(np.minimum(1.0, radii[:, None] / np.maximum(rho, 1e-9)))
        tol = self.params.camera_explains_tolerance
        touches = (np.abs(bearing) <= self.array.half_angles[moving] + widen) & (
            np.abs(rho - ranges[moving]) <= radii[:, None] + tol
        )
        rate = np.where(touches, rates[moving][None, :], np.inf)  # approach rates are negative
        best = np.argmin(rate, axis=1)
        has = np.isfinite(rate[np.arange(rate.shape[0]), best])
        yaw = poses[best[has], 2]
        r = rate[np.flatnonzero(has), best[has]]
        hints[has] = np.column_stack([r * np.cos(yaw), r * np.sin(yaw)])
        return hints

    def _cross_check(self, ranges: FloatArray, pose: FloatArray, cam: FloatArray | None) -> None:
        """Per sensor: does its answer contradict what the camera located in its cone? Two kinds
        of evidence, each with its own count of cycles in a row: the camera's floor points this
        camera cycle (`camera_disagreement`), and still tracks the camera placed recently whose
        centre lies in the cone closer than the answer (`centres_in_cones`; the track's place in
        the world and the robot's odometry pose give the range the sensor should report, also
        where the camera no longer sees, right in front of the robot). A nan answer (no
        information, e.g. the "nothing in range" of a sensor already doubted) neither confirms
        nor clears while there is something to miss; an answer that agrees, or nothing to miss,
        clears. Sensors with a count at its limit are in `doubts`."""
        p = self.params
        tol = p.camera_disagree_tolerance
        unknown = np.isnan(ranges)
        if cam is not None:
            missed = camera_disagreement(self.array, ranges, pose, cam, tol)
            could_miss = camera_disagreement(self.array, np.where(unknown, np.inf, ranges), pose, cam, tol)
            hold = unknown & could_miss
            self._disagree = np.where(missed, self._disagree + 1, np.where(hold, self._disagree, 0))
            self.stats["camera_disagreements"] += int(missed.sum())
        centres, _ = self.tracker.located_tracks(p.track_located_max_age)
        at = centres_in_cones(self.array, ranges, pose, centres, tol)
        track_missed = np.isfinite(at) & ~unknown
        hold = unknown & np.isfinite(at)
        self._track_disagree = np.where(track_missed, self._track_disagree + 1,
                                        np.where(hold, self._track_disagree, 0))
        self._track_miss_at = np.where(np.isfinite(at), at, self._track_miss_at)
        self.stats["track_disagreements"] += int(track_missed.sum())
        doubts: dict[str, str] = {}
        for i in range(len(self.array)):
            reasons = []
            answer = "nothing in range" if np.isposinf(ranges[i]) else (
                "no information" if unknown[i] else f"{ranges[i]:.2f} m")
            if self._disagree[i] >= p.camera_disagree_cycles:
                reasons.append(f"answered {answer} for {int(self._disagree[i])} camera cycles while the camera saw an"
                               " obstacle closer in its cone")
            if self._track_disagree[i] >= p.track_disagree_cycles:
                reasons.append(f"answered {answer} for {int(self._track_disagree[i])} cycles while a still obstacle"
                               f" the camera located lies in its cone {self._track_miss_at[i]:.2f} m away (odometry)")
            if reasons:
                doubts[self.array.names[i]] = "; ".join(reasons)
        self.doubts = doubts

    def _visibility(
        self, ranges: FloatArray, pose: FloatArray, camera_visible: ArrayLike | None
    ) -> Callable[[FloatArray], BoolArray]:
        """Where a missing detection counts as a miss: inside an ultrasonic cone short of its echo,
        inside the camera's free floor, or inside 'nothing in range' cones only where
        far_clear_sources of them agree (one stuck 'far' sensor never clears a track)."""
        margin = self.params.free_space_margin
        region = self._camera_region(camera_visible, margin)
        far = np.isposinf(ranges)
        need = self.params.far_clear_sources

        def visible(q: FloatArray) -> BoolArray:
            free = beam_free_by_sensor(self.array, ranges, pose, q, margin)
            seen = free[:, ~far].any(axis=1)
            if region is not None:
                seen |= np.asarray(shapely.contains_xy(region, q[:, 0], q[:, 1]), dtype=bool)
            far_votes = free[:, far].sum(axis=1)
            unconfirmed = ~seen & (far_votes > 0) & (far_votes < need)
            self.stats["far_clear_unconfirmed"] += int(unconfirmed.sum())
            return seen | (far_votes >= need)

        return visible

    def _camera_region(self, vertices: ArrayLike | None, margin: float) -> shapely.Geometry | None:
        if vertices is None:
            return None
        v = self._points(vertices, "camera_visible")
        if v is None or v.shape[0] < 3:
            return None
        poly = shapely.Polygon(v)
        if not poly.is_valid:
            self.stats["invalid_camera_visible"] += 1
            poly = shapely.make_valid(poly)
        if margin > 0:
            poly = poly.buffer(-margin, quad_segs=2)
        if poly.is_empty:
            return None
        shapely.prepare(poly)
        return poly

    def _record(
        self,
        t: float,
        ranges: FloatArray,
        us_points: FloatArray,
        dropped: BoolArray,
        cam: FloatArray | None,
        centres: FloatArray,
        radii: FloatArray,
        observe_velocity: BoolArray,
        obstacles: ObstacleSet,
        start: float,
        notes: list[str],
    ) -> None:
        self.stats["cycles"] += 1
        self.last = PerceptionFrame(
            t=float(t) if math.isfinite(t) else math.nan,
            ultrasonic_ranges=ranges,
            ultrasonic_points=us_points,
            dropped_arcs=dropped,
            camera_points=np.zeros((0, 2)) if cam is None else cam,
            centres=centres,
            radii=radii,
            observe_velocity=observe_velocity,
            obstacles=obstacles,
            compute_ms=(time.perf_counter() - start) * 1e3,
            notes=notes,
        )


def _share_within(hints: FloatArray, group: NDArray[np.intp]) -> FloatArray:
    """(K, 2) hints where every member of a group (the pieces of one camera cluster: one object)
    gets the group's fastest hint; rows of groups without a hint stay nan."""
    out = hints.copy()
    has = np.isfinite(hints).all(axis=1)
    for g in np.unique(group[has]):
        members = group == g
        cand = np.flatnonzero(members & has)
        best = cand[np.argmax(np.hypot(hints[cand, 0], hints[cand, 1]))]
        out[members] = hints[best]
    return out
