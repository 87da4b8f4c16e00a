"""Tracked obstacle list: detected circles per cycle -> persistent obstacles with velocities.

Each cycle takes the circles detected in it (centres, radii, world frame) and what the sensors
could see. Per track a constant-velocity Kalman filter (per axis; x and y share one 2x2
covariance because the noise is isotropic) predicts the centre to the cycle's time; detections
are assigned to tracks by the Hungarian method (scipy's linear_sum_assignment) on centre
distance, gated; matched tracks are corrected, unmatched detections start tentative tracks,
confirmed after `confirm_hits` hits. A track that is not detected although its centre lies where
a sensor could see it is missed; after `miss_limit` consecutive misses it is forgotten. A track
outside every sensor's view is remembered (coasting at its velocity) until `max_age` seconds after
it was last seen.

Velocities: detections flagged `observe_velocity=False` (e.g. circles fitted to an ultrasonic arc,
which slides along a wall with the robot rather than with the obstacle) correct the position only.
A velocity is reported only when it is significant: the track has `velocity_min_hits` detections,
and the speed is at least `static_speed` and at least `velocity_significance` standard deviations
of its estimate; otherwise the obstacle is reported static (velocity exactly 0). With
`keep_moving` (on by default) a track whose velocity was significant in `keep_moving_after`
cycles in a row with a velocity-observing detection keeps its filtered velocity while that stays at least `static_speed`: evidence
that it stopped is a slow estimate, not an uncertain one (a crosser seen only in pieces, or by
position-only detections, gets no velocity information, and the growing uncertainty alone
would report it standing while it drives on). And a velocity that was significant at the last
detection observing it is reported for up to `velocity_hold` seconds while the track is seen only
in pieces or not at all (it is predicted at that velocity meanwhile, so the planner is told the
motion the tracker itself assumes); a whole position-only detection judges it again by the
grown uncertainty, as above. A held velocity is refuted when whole position-only camera detections keep
placing the track where it was (`refute_after`): a wall's pieces that re-place a static obstacle's
track every cycle cancel its prediction, so the track stands while it is reported moving; after
`refute_after` seconds in which the placed track advanced less than `refute_fraction` of the way
its velocity predicts, the velocity is dropped (counted in `stats["velocities_refuted"]`).

Partial detections (`partial`: a camera cluster cut by the edge of the image) are pieces of an
obstacle whose centre and radius are not the obstacle's: they keep the track alive and move it
only as far as needed to cover them, never shrink it, and give no velocity.

Units and frames: metres, seconds, m/s, in the world (map/odom) frame of REP-105.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray
from pydantic import BaseModel, ConfigDict, Field
from scipy.optimize import linear_sum_assignment

from robotd.planning.obstacles import ObstacleSet

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
Visibility = Callable[[FloatArray], BoolArray]
"""(N, 2) world-frame points [m] -> (N,) True where some sensor could have seen an obstacle."""

_NO_MATCH = 1e9


class TrackerParams(BaseModel):
    """Association, filtering and life-cycle settings of the tracker (every number finite)."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    gate: float = Field(0.5, gt=0, description="largest centre distance of a detection to a predicted track [m]")
    gate_radius_factor: float = Field(
        0.5, ge=0, description="the gate grows by this times the smaller of the two radii"
    )
    confirm_hits: int = Field(2, ge=1, le=1000, description="detections before a track is reported")
    miss_limit: int = Field(3, ge=1, le=1000, description="consecutive misses inside the view before a track is forgotten")
    max_age: float = Field(
        10.0, gt=0, le=3600, description="a track not seen for this long is forgotten anyway [s] (robotd: times "
        "period / 0.1 s below 10 Hz unless set)",
    )
    tentative_max_age: float = Field(
        1.0, gt=0, le=3600, description="an unconfirmed track not seen for this long is dropped [s] (robotd: times "
        "period / 0.1 s below 10 Hz unless set)",
    )
    measurement_sigma: float = Field(0.05, gt=0, description="std of a detected centre [m]")
    acceleration_sigma: float = Field(0.5, gt=0, description="std of an obstacle's acceleration per cycle [m/s^2]")
    initial_speed_sigma: float = Field(1.0, gt=0, description="std of a new track's velocity [m/s]")
    static_speed: float = Field(0.1, ge=0, description="speeds below this are reported as 0 [m/s]")
    velocity_significance: float = Field(2.5, ge=0, description="report a velocity only beyond this many std")
    velocity_min_hits: int = Field(5, ge=1, le=1000, description="detections before a track's velocity is reported")
    max_speed: float = Field(3.0, gt=0, le=100, description="reported speeds are clamped to this [m/s]")
    radius_gain: float = Field(0.5, gt=0, le=1, description="weight of a new detection's radius")
    velocity_size_jump: float = Field(
        0.15, gt=0, le=10, description="a detection whose radius differs from its track's by more than this gives no "
        "velocity [m]: another fit of the same obstacle (a whole arc vs a visible half) moves its centre, not the obstacle",
    )
    keep_moving: bool = Field(
        True, description="a track reported moving for keep_moving_after cycles in a row keeps its filtered velocity "
        "while that is >= static_speed",
    )
    keep_moving_after: int = Field(
        5, ge=1, le=1000, description="cycles in a row with a significant velocity that a detection observed "
        "before keep_moving holds it (a static obstacle's false velocity lasts a few cycles)",
    )
    cover_tolerance: float = Field(
        0.25, ge=0, le=5, description="a detection smaller than its track by more than velocity_size_jump that lies "
        "within the track's circle grown by this is a partial view of it (see partial) [m]",
    )
    velocity_error: float = Field(
        0.08, ge=0, le=10, description="assumed error of a moving track's velocity [m/s]: a track reported moving at "
        "its filtered velocity that no whole detection placed for tau seconds (seen only in pieces or not at all, "
        "predicted at that velocity) is reported with its radius grown by min(velocity_error * tau, drift_margin_max)",
    )
    drift_margin_max: float = Field(0.4, ge=0, le=5, description="cap of that growth [m]")
    refute_after: float = Field(
        2.0, gt=0, le=60, description="a track reported moving that whole position-only camera detections (a split "
        "cluster's pieces) placed for this long is judged by how far they moved it [s]",
    )
    refute_fraction: float = Field(
        0.5, ge=0, le=1, description="a track so judged that advanced less than this fraction of the distance its "
        "velocity predicts is reported static again (the velocity was false)",
    )
    mapped_is_static: bool = Field(
        True, description="a track that a whole position-only detection of mapped structure places (update(mapped=..., "
        "observe_velocity=False)), or whose centre lies on the mapped structure (settle_on), is static: its velocity "
        "is dropped (a shelf's end seen first in the open slid along the shelf with the view, and its held velocity "
        "flew a phantom off the shelf's end at 2-4 m/s)",
    )
    max_tracks: int = Field(256, ge=1, le=4096, description="tracks kept at most (the least recently seen go first)")
    hint_max_age: float = Field(
        1.0, gt=0, le=10, description="a velocity hint (e.g. an ultrasonic range rate) is reported this long [s]"
    )
    velocity_hold: float = Field(
        10.0, ge=0, le=60, description="a velocity that was significant at the last detection observing it is "
        "reported this long while the track is seen only in pieces (partial) or not at all: no evidence that it stopped, "
        "and the track is predicted at that velocity meanwhile [s]",
    )


@dataclass(frozen=True)
class Track:
    """One track as reported: id, centre [m], velocity [m/s] (as reported), radius [m] (no margin),
    confirmed, hits, consecutive misses, and the time it was last seen [s]."""

    id: int
    centre: tuple[float, float]
    velocity: tuple[float, float]
    radius: float
    confirmed: bool
    hits: int
    misses: int
    last_seen: float


def visible_in(*regions: shapely.Geometry) -> Visibility:
    """A visibility function from shapely regions (e.g. sensor field-of-view polygons)."""
    union = shapely.union_all(list(regions)) if regions else shapely.Polygon()
    shapely.prepare(union)

    def visible(points: FloatArray) -> BoolArray:
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        return np.asarray(shapely.contains_xy(union, p[:, 0], p[:, 1]), dtype=bool)

    return visible


class ObstacleTracker:
    """The tracked obstacle list. `update()` once per cycle; `obstacles()` for the planner.

    safety_margin [m] is added to every reported radius HERE (the paper's 10-20 % of the robot
    radius on the fitted circle, section 4.1); detections and `tracks` carry the fitted radius.
    """

    def __init__(self, params: TrackerParams | None = None, safety_margin: float = 0.0) -> None:
        if not np.isfinite(safety_margin) or safety_margin < 0:
            raise ValueError(f"safety_margin must be finite and >= 0, got {safety_margin}")
        self.params = params or TrackerParams()
        self.safety_margin = float(safety_margin)
        self.stats: Counter[str] = Counter()
        self._t: float | None = None
        self._next_id = 0
        self._alloc(0)

    def _alloc(self, n: int) -> None:
        self._id = np.zeros(n, dtype=np.int64)
        self._pos = np.zeros((n, 2))
        self._vel = np.zeros((n, 2))
        self._cov = np.zeros((n, 2, 2))
        self._radius = np.zeros(n)
        self._hits = np.zeros(n, dtype=np.int64)
        self._misses = np.zeros(n, dtype=np.int64)
        self._last_seen = np.zeros(n)
        self._confirmed = np.zeros(n, dtype=bool)
        self._hint = np.full((n, 2), np.nan)
        self._hint_t = np.full(n, -np.inf)
        self._located_t = np.full(n, -np.inf)
        self._fixed_t = np.full(n, -np.inf)  # a whole detection last corrected the position (not a piece)
        self._moving = np.zeros(n, dtype=bool)
        self._significant_run = np.zeros(n, dtype=np.int64)
        self._observed = np.zeros(n, dtype=bool)
        self._verdict = np.zeros(n, dtype=bool)  # significant at the last detection that observed the velocity
        self._verdict_t = np.full(n, -np.inf)
        self._born = np.zeros(n)  # spawn time [s]
        self._ever_moved = np.zeros(n, dtype=bool)  # ever reported moving at its filtered velocity
        self._mapped = np.zeros(n, dtype=bool)  # a map keeps it (update(mapped=...)): reported only while moving
        self._anchor = np.full((n, 2), np.nan)  # where position-only placements of a held track began
        self._anchor_t = np.full(n, np.nan)

    def reset(self) -> None:
        """Forget every track (e.g. after the robot was relocalised)."""
        self._t = None
        self._alloc(0)

    def __len__(self) -> int:
        return int(self._id.shape[0])

    # ---------------------------------------------------------------- the cycle
    def update(
        self,
        t: float,
        centres: ArrayLike,
        radii: ArrayLike,
        visible: Visibility | None = None,
        observe_velocity: ArrayLike | None = None,
        velocity_hint: ArrayLike | None = None,
        located: ArrayLike | None = None,
        partial: ArrayLike | None = None,
        refreshed: ArrayLike | None = None,
        mapped: ArrayLike | None = None,
    ) -> ObstacleSet:
        """Advance to time t [s] with this cycle's detections and return `obstacles()`.

        centres (K, 2) [m] and radii (K,) [m] in the world frame; visible: where the sensors could
        see this cycle (None: nowhere, so nothing is forgotten except by age); observe_velocity
        (K,) bool, default all True; velocity_hint (K, 2) [m/s], nan rows for none: a velocity
        measured otherwise (e.g. an ultrasonic range rate along its beam), reported for a track
        whose filtered velocity is not significant, for `hint_max_age` after its last hint;
        located (K,) bool, default all False: the detection places the obstacle itself (a camera
        cluster), not just somewhere on an ultrasonic arc (see `located_tracks`); partial (K,)
        bool, default all False: the detection is a piece of its obstacle cut by the edge of the
        sensor's view (a camera cluster at the image's border), so neither its centre nor its
        radius is the obstacle's: it is associated anywhere within a track's radius (+ gate), it
        moves the track only as far as needed to cover it, never shrinks it, and gives no
        velocity; refreshed: ids of tracks (`Track.id`, as `still_tracks` gives them) that a
        measurement re-observed this cycle without placing them (an ultrasonic echo at the range
        the track explains): they count as seen, nothing else changes. Bad rows (non-finite,
        negative radius) are dropped and counted in `stats`; a bad or
        backwards time is counted and treated as no elapsed time. mapped (K,) bool, default all
        False: a map of static structure (robotd.perception.wall_map) keeps what the detection saw,
        so its track, unless it is reported moving at its filtered velocity, is left out of `obstacles()` (a located
        detection sets or clears the flag; others leave it).
        """
        if not np.isfinite(t):
            self.stats["bad_time"] += 1
            return self.obstacles()
        dt = 0.0 if self._t is None else t - self._t
        if dt < 0:
            self.stats["time_regressed"] += 1
            dt = 0.0
        self._t = t if self._t is None else max(self._t, t)
        try:
            k = int(np.size(np.asarray(radii, dtype=float)))
        except (TypeError, ValueError):
            k = 0
        hint = self._hints(velocity_hint, k)
        loc = self._located(located, k)
        part = self._located(partial, k)
        mapd = self._located(mapped, k)
        c, r, obs_vel, hint, loc, part, mapd = self._clean(centres, radii, observe_velocity, hint, loc, part, mapd)
        self.stats["cycles"] += 1
        self.stats["detections"] += len(r)

        self._predict(dt)
        det_for_track, track_for_det = self._associate(c, r, part)
        matched = det_for_track >= 0
        self._observed = np.zeros(len(self), dtype=bool)  # a detection observed the track's velocity
        if matched.any():
            part = part.copy()
            rows, dets = np.flatnonzero(matched), det_for_track[matched]
            view = obs_vel[dets]  # whole clusters only: arcs and a split cluster's pieces keep their update
            part[dets[view]] |= self._inside(rows[view], c[dets[view]], r[dets[view]])
            self._observed[rows] = obs_vel[dets] & ~part[dets]
            self._correct(rows, c[dets], r[dets], obs_vel[dets], t, part[dets])
            significant = self._significant()
            self._verdict[self._observed] = significant[self._observed]
            self._verdict_t[self._observed] = t
            placed = rows[~obs_vel[dets] & ~part[dets]]  # a whole detection placed it without its velocity
            self._verdict[placed] &= significant[placed]
            self._anchor[self._observed] = np.nan
            self._refute(rows[~obs_vel[dets] & ~part[dets] & loc[dets]], t)
            if self.params.mapped_is_static:
                # static structure the map keeps, placed where the view puts it: it does not move
                self._settle(rows[mapd[dets] & ~obs_vel[dets] & ~part[dets] & loc[dets]])
            h = hint[dets]
            has = np.isfinite(h).all(axis=1)
            self._hint[rows[has]] = h[has]
            self._hint_t[rows[has]] = t
            self._located_t[rows[loc[dets]]] = t
            self._mapped[rows[loc[dets]]] = mapd[dets[loc[dets]]]
        unmatched = np.flatnonzero(~matched)
        if unmatched.size and visible is not None:
            seen = np.asarray(visible(self._pos[unmatched]), dtype=bool).reshape(-1)
            if seen.shape[0] == unmatched.size:
                self._misses[unmatched[seen]] += 1
            else:
                self.stats["bad_visibility"] += 1
        if refreshed is not None:
            again = np.isin(self._id, np.asarray(refreshed, dtype=np.int64).reshape(-1)) & ~matched
            self._last_seen[again] = t
            self.stats["refreshed"] += int(again.sum())
        self._forget(t)
        new = track_for_det < 0
        self._spawn(c[new], r[new], t, hint[new], loc[new], mapd[new])
        self._update_moving()
        self._ever_moved |= self._reported()[1]
        return self.obstacles()

    def _located(self, located: ArrayLike | None, k: int) -> BoolArray:
        if located is None:
            return np.zeros(k, dtype=bool)
        try:
            loc = np.asarray(located, dtype=bool).reshape(-1)
        except (TypeError, ValueError):
            loc = np.zeros(0, dtype=bool)
        if loc.shape[0] != k:
            self.stats["bad_located"] += 1
            return np.zeros(k, dtype=bool)
        return loc

    def _hints(self, velocity_hint: ArrayLike | None, k: int) -> FloatArray:
        if velocity_hint is None:
            return np.full((k, 2), np.nan)
        try:
            h = np.asarray(velocity_hint, dtype=float).reshape(-1, 2)
        except (TypeError, ValueError):
            h = np.zeros((0, 2))
        if h.shape[0] != k:
            self.stats["bad_velocity_hints"] += 1
            return np.full((k, 2), np.nan)
        return h

    def _clean(
        self, centres: ArrayLike, radii: ArrayLike, observe_velocity: ArrayLike | None, hint: FloatArray,
        loc: BoolArray, part: BoolArray, mapd: BoolArray,
    ) -> tuple[FloatArray, FloatArray, BoolArray, FloatArray, BoolArray, BoolArray, BoolArray]:
        try:
            c = np.asarray(centres, dtype=float).reshape(-1, 2)
            r = np.asarray(radii, dtype=float).reshape(-1)
            ov = (
                np.ones(r.shape[0], dtype=bool)
                if observe_velocity is None
                else np.asarray(observe_velocity, dtype=bool).reshape(-1)
            )
            if (c.shape[0] != r.shape[0] or ov.shape[0] != r.shape[0] or hint.shape[0] != r.shape[0]
                    or loc.shape[0] != r.shape[0] or part.shape[0] != r.shape[0] or mapd.shape[0] != r.shape[0]):
                raise ValueError("detection arrays disagree in length")
        except (TypeError, ValueError):
            self.stats["bad_detections"] += 1
            none = np.zeros(0, dtype=bool)
            return np.zeros((0, 2)), np.zeros(0), none, np.zeros((0, 2)), none, none, none
        good = np.isfinite(c).all(axis=1) & np.isfinite(r) & (r >= 0)
        if not good.all():
            self.stats["dropped_detections"] += int((~good).sum())
        return c[good], r[good], ov[good], hint[good], loc[good], part[good], mapd[good]

    def _predict(self, dt: float) -> None:
        if dt == 0.0 or len(self) == 0:
            return
        self._pos += self._vel * dt
        f = np.array([[1.0, dt], [0.0, 1.0]])
        g = np.array([0.5 * dt * dt, dt])
        q = self.params.acceleration_sigma**2 * np.outer(g, g)
        self._cov = f @ self._cov @ f.T + q

    def _associate(self, c: FloatArray, r: FloatArray, part: BoolArray) -> tuple[np.ndarray, np.ndarray]:
        """det_for_track (T,) detection index or -1; track_for_det (K,) track index or -1."""
        n_tracks, n_det = len(self), c.shape[0]
        det_for_track = np.full(n_tracks, -1, dtype=np.intp)
        track_for_det = np.full(n_det, -1, dtype=np.intp)
        if n_tracks == 0 or n_det == 0:
            return det_for_track, track_for_det
        dist = np.hypot(self._pos[:, None, 0] - c[None, :, 0], self._pos[:, None, 1] - c[None, :, 1])
        gate = self.params.gate + self.params.gate_radius_factor * np.minimum(self._radius[:, None], r[None, :])
        gate = np.where(part[None, :], np.maximum(gate, self.params.gate + self._radius[:, None]), gate)
        allowed = dist <= gate
        rows, cols = linear_sum_assignment(np.where(allowed, dist, _NO_MATCH))
        ok = allowed[rows, cols]
        det_for_track[rows[ok]] = cols[ok]
        track_for_det[cols[ok]] = rows[ok]
        return det_for_track, track_for_det

    def _correct(self, idx: np.ndarray, z: FloatArray, zr: FloatArray, obs_vel: BoolArray, t: float,
                 part: BoolArray) -> None:
        if part.any():  # a piece cut by the view's edge: cover it, nothing more
            self._cover(idx[part], z[part], zr[part], t)
            keep = ~part
            idx, z, zr, obs_vel = idx[keep], z[keep], zr[keep], obs_vel[keep]
            if idx.size == 0:
                return
        p = self._cov[idx]  # (m, 2, 2)
        rvar = self.params.measurement_sigma**2
        s = p[:, 0, 0] + rvar
        k0 = p[:, 0, 0] / s
        same_fit = np.abs(zr - self._radius[idx]) <= self.params.velocity_size_jump
        self.stats["size_jumps"] += int((obs_vel & ~same_fit).sum())
        k1 = np.where(obs_vel & same_fit, p[:, 1, 0] / s, 0.0)
        innov = z - self._pos[idx]
        self._pos[idx] += k0[:, None] * innov
        self._vel[idx] += k1[:, None] * innov
        # Joseph form (valid for the position-only gain too): P = A P A^T + K R K^T, A = I - K H
        a = np.zeros_like(p)
        a[:, 0, 0] = 1.0 - k0
        a[:, 1, 0] = -k1
        a[:, 1, 1] = 1.0
        kk = np.stack([np.stack([k0 * k0, k0 * k1], axis=-1), np.stack([k1 * k0, k1 * k1], axis=-1)], axis=-2)
        self._cov[idx] = a @ p @ np.swapaxes(a, 1, 2) + rvar * kk
        self._radius[idx] += self.params.radius_gain * (zr - self._radius[idx])
        self._hits[idx] += 1
        self._misses[idx] = 0
        self._last_seen[idx] = t
        self._fixed_t[idx] = t
        self._confirmed[idx] |= self._hits[idx] >= self.params.confirm_hits

    def _inside(self, idx: np.ndarray, z: FloatArray, zr: FloatArray) -> BoolArray:
        """(m,) True where a detection is much smaller than its track and inside it (a view of part
        of the obstacle: the visible half's enclosing circle, an ultrasonic arc's piece)."""
        pr = self.params
        dist = np.hypot(z[:, 0] - self._pos[idx, 0], z[:, 1] - self._pos[idx, 1])
        inside = (zr < self._radius[idx] - pr.velocity_size_jump) & (dist + zr <= self._radius[idx] + pr.cover_tolerance)
        self.stats["covered_detections"] += int(inside.sum())
        return np.asarray(inside, dtype=bool)

    def _cover(self, idx: np.ndarray, z: FloatArray, zr: FloatArray, t: float) -> None:
        """Partial detections: move each track just far enough that its circle, grown by
        cover_tolerance, covers the piece (radius unchanged unless the piece is larger); count a
        hit; no velocity information."""
        d = z - self._pos[idx]
        dist = np.hypot(d[:, 0], d[:, 1])
        self._radius[idx] = np.maximum(self._radius[idx], zr)
        # only what lies beyond the track by more than cover_tolerance moves it: a piece's circle
        # (the visible half's chord circle, a cut cluster) bulges a little beyond the obstacle, and
        # moving the track by that bulge every other cycle, unknown to the filter, ratchets up a
        # velocity that is not there
        excess = np.maximum(dist + zr - self._radius[idx] - self.params.cover_tolerance, 0.0)
        unit = d / np.maximum(dist, 1e-9)[:, None]
        self._pos[idx] += unit * excess[:, None]
        self._hits[idx] += 1
        self._misses[idx] = 0
        self._last_seen[idx] = t
        self._confirmed[idx] |= self._hits[idx] >= self.params.confirm_hits
        self.stats["partial_detections"] += int(idx.size)

    def _refute(self, placed: np.ndarray, t: float) -> None:
        """Tracks `placed` by whole position-only camera detections at time t [s]: a track reported moving at
        its filtered velocity that these placements held still (it advanced less than refute_fraction
        of what its velocity predicts over refute_after seconds) is reported static again."""
        pr = self.params
        held = self._reported()[1][placed]
        self._anchor[placed[~held]] = np.nan
        idx = placed[held]
        if idx.size == 0:
            return
        fresh = ~np.isfinite(self._anchor_t[idx])
        self._anchor[idx[fresh]] = self._pos[idx[fresh]]
        self._anchor_t[idx[fresh]] = t
        idx = idx[~fresh & (t - self._anchor_t[idx] >= pr.refute_after)]
        if idx.size == 0:
            return
        v = self._vel[idx]
        speed = np.hypot(v[:, 0], v[:, 1])
        advanced = np.einsum("ij,ij->i", self._pos[idx] - self._anchor[idx], v) / np.maximum(speed, 1e-9)
        still = advanced < pr.refute_fraction * speed * (t - self._anchor_t[idx])
        gone = idx[still]
        self._settle(gone)
        self.stats["velocities_refuted"] += int(gone.size)
        self._anchor[idx] = self._pos[idx]  # the next window starts here
        self._anchor_t[idx] = t

    def settle_on(self, on_structure: Callable[[FloatArray], BoolArray]) -> int:
        """Tracks reported moving at their filtered velocity whose centre on_structure ((L, 2) [m] ->
        (L,) bool) puts on static structure (a wall map's cells) are static; returns how many. An
        obstacle's centre lies its radius away from any wall: a track on one is a piece of it that
        slid along with the view. Call after update(); obstacles() then reports them static."""
        rows = np.flatnonzero(self._confirmed & self._reported()[1])
        if rows.size == 0:
            return 0
        rows = rows[np.asarray(on_structure(self._pos[rows]), dtype=bool).reshape(-1)]
        self._settle(rows)
        self.stats["velocities_on_structure"] += int(rows.size)
        return int(rows.size)

    def _settle(self, rows: np.ndarray) -> None:
        """The tracks `rows` are static: velocity 0, its variance a new track's, no verdict."""
        self._vel[rows] = 0.0
        self._cov[rows, 0, 1] = self._cov[rows, 1, 0] = 0.0
        self._cov[rows, 1, 1] = self.params.initial_speed_sigma**2
        self._moving[rows] = self._verdict[rows] = False
        self._significant_run[rows] = 0

    def _update_moving(self) -> None:
        """A track seen moving (a significant velocity in keep_moving_after cycles in a row whose
        detections observed it) stays moving while its filtered speed is at least static_speed:
        evidence that it stopped is a slow estimate, not an uncertain one."""
        pr = self.params
        speed = np.hypot(self._vel[:, 0], self._vel[:, 1])
        significant = self._significant()
        self._significant_run = np.where(significant, self._significant_run + self._observed, 0)
        established = significant & (self._significant_run >= pr.keep_moving_after)
        self._moving = (self._moving | established) & (speed >= pr.static_speed) & pr.keep_moving

    def _significant(self) -> BoolArray:
        pr = self.params
        speed = np.hypot(self._vel[:, 0], self._vel[:, 1])
        sigma = np.sqrt(np.maximum(self._cov[:, 1, 1], 0.0))
        return np.asarray(
            (speed >= pr.static_speed) & (speed >= pr.velocity_significance * sigma) & (speed > 0)
            & (self._hits >= pr.velocity_min_hits), dtype=bool)

    def _forget(self, t: float) -> None:
        pr = self.params
        age = t - self._last_seen
        drop = (
            (self._confirmed & (self._misses >= pr.miss_limit))
            | (~self._confirmed & (self._misses >= 1))
            | (age > pr.max_age)
            | (~self._confirmed & (age > pr.tentative_max_age))
        )
        if drop.any():
            self.stats["forgotten"] += int((drop & self._confirmed).sum())
            self.stats["dropped_tentative"] += int((drop & ~self._confirmed).sum())
            self._keep(np.flatnonzero(~drop))

    def _spawn(self, c: FloatArray, r: FloatArray, t: float, hint: FloatArray, loc: BoolArray, mapd: BoolArray) -> None:
        n = c.shape[0]
        if n == 0:
            return
        pr = self.params
        cov = np.zeros((n, 2, 2))
        cov[:, 0, 0] = pr.measurement_sigma**2
        cov[:, 1, 1] = pr.initial_speed_sigma**2
        ids = np.arange(self._next_id, self._next_id + n)
        self._next_id += n
        self._id = np.concatenate([self._id, ids])
        self._pos = np.concatenate([self._pos, c])
        self._vel = np.concatenate([self._vel, np.zeros((n, 2))])
        self._cov = np.concatenate([self._cov, cov])
        self._radius = np.concatenate([self._radius, r])
        self._hits = np.concatenate([self._hits, np.ones(n, dtype=np.int64)])
        self._misses = np.concatenate([self._misses, np.zeros(n, dtype=np.int64)])
        self._last_seen = np.concatenate([self._last_seen, np.full(n, t)])
        self._confirmed = np.concatenate([self._confirmed, np.full(n, pr.confirm_hits <= 1)])
        has: BoolArray = np.asarray(np.isfinite(hint).all(axis=1), dtype=bool)
        self._hint = np.concatenate([self._hint, np.where(has[:, None], hint, np.nan)])
        self._hint_t = np.concatenate([self._hint_t, np.where(has, t, -np.inf)])
        self._located_t = np.concatenate([self._located_t, np.where(loc, t, -np.inf)])
        self._fixed_t = np.concatenate([self._fixed_t, np.full(n, t)])
        self._moving = np.concatenate([self._moving, np.zeros(n, dtype=bool)])
        self._significant_run = np.concatenate([self._significant_run, np.zeros(n, dtype=np.int64)])
        self._observed = np.concatenate([self._observed, np.zeros(n, dtype=bool)])
        self._verdict = np.concatenate([self._verdict, np.zeros(n, dtype=bool)])
        self._verdict_t = np.concatenate([self._verdict_t, np.full(n, -np.inf)])
        self._born = np.concatenate([self._born, np.full(n, t)])
        self._ever_moved = np.concatenate([self._ever_moved, np.zeros(n, dtype=bool)])
        self._mapped = np.concatenate([self._mapped, mapd])
        self._anchor = np.concatenate([self._anchor, np.full((n, 2), np.nan)])
        self._anchor_t = np.concatenate([self._anchor_t, np.full(n, np.nan)])
        self.stats["spawned"] += n
        if len(self) > pr.max_tracks:
            self.stats["track_overflow"] += len(self) - pr.max_tracks
            order = np.argsort(-self._last_seen, kind="stable")[: pr.max_tracks]
            self._keep(np.sort(order))

    def _keep(self, idx: np.ndarray) -> None:
        for name in ("_id", "_pos", "_vel", "_cov", "_radius", "_hits", "_misses", "_last_seen", "_confirmed",
                     "_hint", "_hint_t", "_located_t", "_fixed_t", "_moving", "_significant_run", "_observed", "_verdict", "_verdict_t", "_born", "_ever_moved", "_mapped", "_anchor", "_anchor_t"):
            setattr(self, name, getattr(self, name)[idx])

    # ---------------------------------------------------------------- output
    def reported_velocity(self) -> FloatArray:
        """(T,) velocities as reported [m/s]: 0 unless significant, clamped to max_speed."""
        return self._reported()[0]

    def _reported(self) -> tuple[FloatArray, BoolArray]:
        """The reported velocities (T, 2) [m/s] and (T,) True where one is the filter's (not a hint)."""
        pr = self.params
        speed = np.hypot(self._vel[:, 0], self._vel[:, 1])
        now = -np.inf if self._t is None else self._t
        held = self._verdict & (now - self._verdict_t <= pr.velocity_hold)
        significant = self._significant() | ((self._moving | held) & (speed >= pr.static_speed))
        scale = np.where(significant, np.minimum(1.0, pr.max_speed / np.where(speed > 0, speed, 1.0)), 0.0)
        out = self._vel * scale[:, None]
        use_hint = ~significant & np.isfinite(self._hint).all(axis=1) & (now - self._hint_t <= pr.hint_max_age)
        if use_hint.any():
            h = self._hint[use_hint]
            hs = np.hypot(h[:, 0], h[:, 1])
            out[use_hint] = h * np.minimum(1.0, pr.max_speed / np.where(hs > 0, hs, 1.0))[:, None]
        return out, np.asarray(significant, dtype=bool)

    def obstacles(self) -> ObstacleSet:
        """The confirmed tracks as circles at the last update's time: centre [m], radius + the
        safety margin [m], reported velocity [m/s]; a mapped track (update(mapped=...)) only while
        it is reported moving at its filtered velocity (a range-rate hint on mapped structure is a
        corner's echo, not motion)."""
        velocity, filtered = self._reported()
        keep = self._confirmed & ~(self._mapped & ~filtered)
        if not keep.any():
            return ObstacleSet.empty()
        radius = self._radius + self.safety_margin + self._drift_margin(filtered)
        return ObstacleSet.circles(self._pos[keep].copy(), radius[keep], velocity[keep])

    def _drift_margin(self, filtered: BoolArray) -> FloatArray:
        """(T,) how far [m] a track predicted at its filtered velocity (`filtered`) may have drifted from
        the obstacle since a whole detection last placed it; 0 for the rest (static, or moving at a hint,
        which is measured anew whenever it is reported)."""
        pr = self.params
        now = -np.inf if self._t is None else self._t
        unobserved = np.where(filtered, np.maximum(now - self._fixed_t, 0.0), 0.0)
        return np.minimum(pr.velocity_error * unobserved, pr.drift_margin_max)

    @property
    def tracks(self) -> list[Track]:
        """Every track (tentative ones too), for telemetry and tests."""
        vel = self.reported_velocity()
        return [
            Track(
                id=int(self._id[i]),
                centre=(float(self._pos[i, 0]), float(self._pos[i, 1])),
                velocity=(float(vel[i, 0]), float(vel[i, 1])),
                radius=float(self._radius[i]),
                confirmed=bool(self._confirmed[i]),
                hits=int(self._hits[i]),
                misses=int(self._misses[i]),
                last_seen=float(self._last_seen[i]),
            )
            for i in range(len(self))
        ]

    def still_tracks(self) -> tuple[NDArray[np.int64], FloatArray, FloatArray]:
        """Confirmed tracks reported static: ids (L,), centres (L, 2) [m] at the last update's
        time, world frame, and radii (L,) [m] (no margin)."""
        if self._t is None or len(self) == 0:
            return np.zeros(0, dtype=np.int64), np.zeros((0, 2)), np.zeros(0)
        keep = self._still()
        return self._id[keep].copy(), self._pos[keep].copy(), self._radius[keep].copy()

    def _still(self) -> BoolArray:
        return np.asarray(self._confirmed & ~np.any(self.reported_velocity() != 0.0, axis=1), dtype=bool)

    def settled_tracks(self, min_age: float) -> FloatArray:
        """(L, 2) centres [m] of the confirmed tracks that were never reported moving at their filtered
        velocity and were first seen at least min_age [s] before the last update (a desk, not a
        crosser: a crosser in view is reported moving within a second)."""
        if self._t is None or len(self) == 0:
            return np.zeros((0, 2))
        keep = self._confirmed & ~self._ever_moved & (self._t - self._born >= min_age)
        return self._pos[keep].copy()

    def moving_tracks(self, t: float) -> tuple[FloatArray, FloatArray]:
        """Confirmed tracks reported moving at their filtered velocity: centres (L, 2) [m] predicted to
        time t [s], world frame, and radii (L,) [m] (no margin)."""
        if self._t is None or len(self) == 0:
            return np.zeros((0, 2)), np.zeros(0)
        keep = self._confirmed & self._reported()[1]
        dt = max(t - self._t, 0.0) if np.isfinite(t) else 0.0
        return self._pos[keep] + self._vel[keep] * dt, self._radius[keep].copy()

    def located_tracks(self, max_age: float) -> tuple[FloatArray, FloatArray]:
        """Confirmed tracks reported static whose place a locating detection (a camera cluster,
        see `update(located=...)`) confirmed within the last max_age [s]: centres (L, 2) [m] at
        the last update's time, world frame, and radii (L,) [m] (no margin). What a range sensor
        whose cone holds one of these centres must echo (the obstacle's surface lies between the
        sensor and its centre)."""
        if self._t is None or len(self) == 0:
            return np.zeros((0, 2)), np.zeros(0)
        keep = self._still() & (self._t - self._located_t <= max_age)
        return self._pos[keep].copy(), self._radius[keep].copy()

    def velocity_estimates(self) -> FloatArray:
        """(T,) the filters' raw velocity estimates [m/s], before significance gating."""
        return self._vel.copy()
