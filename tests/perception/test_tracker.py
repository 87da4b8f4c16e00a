"""The tracked obstacle list: association, confirmation, velocity, forgetting, memory, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from robotd.perception.tracker import ObstacleTracker, TrackerParams, visible_in

DT = 0.1


def everywhere(points: np.ndarray) -> np.ndarray:
    return np.ones(len(points), dtype=bool)


def nowhere(points: np.ndarray) -> np.ndarray:
    return np.zeros(len(points), dtype=bool)


def test_a_detection_is_reported_once_confirmed_with_the_margin_added() -> None:
    tr = ObstacleTracker(TrackerParams(confirm_hits=2), safety_margin=0.06)
    assert len(tr.update(0.0, [[2.0, 1.0]], [0.3])) == 0  # tentative
    out = tr.update(DT, [[2.0, 1.0]], [0.3])
    assert len(out) == 1
    assert out.center[0] == pytest.approx([2.0, 1.0])
    assert out.semi_axes[0] == pytest.approx([0.36, 0.36])  # fitted 0.3 + margin 0.06
    assert tr.tracks[0].radius == pytest.approx(0.3)  # tracks keep the fitted radius


def test_association_keeps_identities_of_nearby_obstacles() -> None:
    rng = np.random.default_rng(1)
    tr = ObstacleTracker()
    truth = np.array([[2.0, 0.0], [2.0, 0.7], [5.0, 3.0]])
    ids = None
    for k in range(40):
        order = rng.permutation(3)  # detections come in any order
        tr.update(k * DT, (truth + rng.normal(0, 0.03, truth.shape))[order], np.full(3, 0.2), everywhere)
        by_pos = sorted(tr.tracks, key=lambda trk: trk.centre[1])  # y: 0, 0.7, 3 apart
        now = [trk.id for trk in by_pos]
        assert len(now) == 3
        ids = ids or now
        assert now == ids
    centres = np.array(sorted(trk.centre for trk in tr.tracks))
    assert centres == pytest.approx(truth[np.lexsort((truth[:, 1], truth[:, 0]))], abs=0.05)


def test_two_obstacles_passing_each_other_keep_their_tracks() -> None:
    tr = ObstacleTracker()
    for k in range(30):
        t = k * DT
        a = (1.0 + 0.5 * t, 0.0)
        b = (4.0 - 0.5 * t, 0.8)
        tr.update(t, [b, a] if k % 2 else [a, b], [0.2, 0.2], everywhere)
    tracks = sorted(tr.tracks, key=lambda trk: trk.centre[1])
    assert len(tracks) == 2
    assert tracks[0].velocity == pytest.approx((0.5, 0.0), abs=0.1)
    assert tracks[1].velocity == pytest.approx((-0.5, 0.0), abs=0.1)


def test_velocity_of_a_moving_circle() -> None:
    rng = np.random.default_rng(2)
    tr = ObstacleTracker()
    v = np.array([0.4, -0.3])
    for k in range(40):
        t = k * DT
        out = tr.update(t, [np.array([1.0, 2.0]) + v * t + rng.normal(0, 0.03, 2)], [0.25], everywhere)
    assert out.velocity[0] == pytest.approx(v, abs=0.08)
    assert out.center[0] == pytest.approx([1.0, 2.0] + v * 3.9, abs=0.06)


def test_static_obstacles_come_out_with_zero_velocity() -> None:
    # centres jitter by 5 cm (the filter's assumed noise): the raw estimate wanders by about
    # 0.1 m/s, the reported velocity stays exactly 0 in all but a rare cycle
    nonzero, cycles, speeds = 0, 0, []
    for seed in range(10):
        rng = np.random.default_rng(seed)
        tr = ObstacleTracker()
        for k in range(300):
            out = tr.update(k * DT, [np.array([3.0, 1.0]) + rng.normal(0, 0.05, 2)], [0.3], everywhere)
            if len(out):
                cycles += 1
                nonzero += int(np.any(out.velocity != 0.0))
                speeds.append(float(np.hypot(*out.velocity[0])))
        assert np.abs(tr.velocity_estimates()).max() > 0.0  # there is something to suppress
    assert nonzero <= 0.005 * cycles
    assert np.mean(speeds) < 0.005


def test_position_only_detections_do_not_create_a_velocity() -> None:
    tr = ObstacleTracker()
    for k in range(30):
        t = k * DT
        out = tr.update(t, [[1.0 + 0.5 * t, 0.0]], [0.3], everywhere, observe_velocity=[False])
    assert out.velocity[0] == pytest.approx([0.0, 0.0])
    assert tr.velocity_estimates()[0] == pytest.approx([0.0, 0.0])
    assert out.center[0, 0] == pytest.approx(1.0 + 0.5 * 2.9, abs=0.1)  # the position follows


def test_forgotten_after_misses_inside_the_view() -> None:
    tr = ObstacleTracker(TrackerParams(miss_limit=3))
    for k in range(5):
        tr.update(k * DT, [[2.0, 0.0]], [0.3], everywhere)
    counts = [len(tr.update((5 + k) * DT, np.zeros((0, 2)), np.zeros(0), everywhere)) for k in range(4)]
    assert counts == [1, 1, 0, 0]
    assert tr.stats["forgotten"] == 1


def test_a_single_detection_in_between_resets_the_misses() -> None:
    tr = ObstacleTracker(TrackerParams(miss_limit=3))
    t = 0.0
    for _ in range(3):
        tr.update(t, [[2.0, 0.0]], [0.3], everywhere)
        t += DT
    for _ in range(2):
        tr.update(t, np.zeros((0, 2)), np.zeros(0), everywhere)
        t += DT
    tr.update(t, [[2.0, 0.0]], [0.3], everywhere)
    t += DT
    for _ in range(2):
        assert len(tr.update(t, np.zeros((0, 2)), np.zeros(0), everywhere)) == 1
        t += DT


def test_remembered_outside_every_view_until_max_age() -> None:
    tr = ObstacleTracker(TrackerParams(max_age=2.0))
    for k in range(5):
        tr.update(k * DT, [[2.0, 0.0]], [0.3], everywhere)
    last_seen = 4 * DT
    present = {}
    for k in range(1, 30):
        t = last_seen + k * DT
        present[round(t - last_seen, 1)] = len(tr.update(t, np.zeros((0, 2)), np.zeros(0), nowhere))
    assert present[1.0] == 1 and present[2.0] == 1
    assert present[2.1] == 0


def test_only_the_tracks_inside_the_view_are_forgotten() -> None:
    view = visible_in(shapely.box(0.0, -1.0, 3.0, 1.0))  # sees x in [0, 3]
    tr = ObstacleTracker()
    for k in range(4):
        tr.update(k * DT, [[2.0, 0.0], [5.0, 0.0]], [0.3, 0.3], view)
    for k in range(4, 10):
        out = tr.update(k * DT, np.zeros((0, 2)), np.zeros(0), view)
    assert out.center == pytest.approx(np.array([[5.0, 0.0]]))


def test_a_moving_track_coasts_out_of_view() -> None:
    tr = ObstacleTracker()
    for k in range(30):
        tr.update(k * DT, [[0.5 * k * DT, 0.0]], [0.2], everywhere)
    x_last = tr.tracks[0].centre[0]
    out = tr.update(3.9, np.zeros((0, 2)), np.zeros(0), nowhere)
    assert out.center[0, 0] == pytest.approx(x_last + 0.5 * 1.0, abs=0.1)


def test_unconfirmed_tracks_are_dropped_when_missed_or_old() -> None:
    tr = ObstacleTracker(TrackerParams(confirm_hits=3, tentative_max_age=0.5))
    tr.update(0.0, [[1.0, 0.0]], [0.2], everywhere)
    tr.update(DT, np.zeros((0, 2)), np.zeros(0), everywhere)
    assert len(tr) == 0
    tr.update(0.2, [[1.0, 0.0]], [0.2], nowhere)
    for k in range(1, 7):
        tr.update(0.2 + k * DT, np.zeros((0, 2)), np.zeros(0), nowhere)
    assert len(tr) == 0
    assert tr.stats["dropped_tentative"] == 2


def test_a_jump_beyond_the_gate_starts_a_new_track() -> None:
    tr = ObstacleTracker(TrackerParams(gate=0.5, gate_radius_factor=0.0))
    for k in range(3):
        tr.update(k * DT, [[1.0, 0.0]], [0.1], everywhere)
    first = tr.tracks[0].id
    tr.update(0.3, [[2.0, 0.0]], [0.1], everywhere)
    ids = sorted(trk.id for trk in tr.tracks)
    assert first in ids and len(ids) == 2


def test_bad_detections_are_dropped_and_counted() -> None:
    tr = ObstacleTracker(TrackerParams(confirm_hits=1))
    out = tr.update(0.0, [[1.0, 0.0], [np.nan, 0.0], [2.0, np.inf], [3.0, 0.0]], [0.2, 0.2, 0.2, -1.0])
    assert len(out) == 1
    assert tr.stats["dropped_detections"] == 3
    tr.update(0.1, [[1.0, 0.0]], [0.2, 0.3])  # lengths disagree
    assert tr.stats["bad_detections"] == 1
    tr.update(0.2, "garbage", None)  # type: ignore[arg-type]
    assert tr.stats["bad_detections"] == 2
    assert len(tr.obstacles()) == 1 and tr.obstacles().is_finite()


def test_bad_and_backward_times_do_not_move_anything() -> None:
    tr = ObstacleTracker(TrackerParams(confirm_hits=1))
    for k in range(20):
        tr.update(k * DT, [[0.5 * k * DT, 0.0]], [0.2], everywhere)
    before = tr.obstacles().center.copy()
    tr.update(math.nan, np.zeros((0, 2)), np.zeros(0), everywhere)
    tr.update(0.5, np.zeros((0, 2)), np.zeros(0), nowhere)  # back in time: no prediction step
    assert tr.stats["bad_time"] == 1 and tr.stats["time_regressed"] == 1
    assert tr.obstacles().center == pytest.approx(before)


def test_track_count_is_bounded() -> None:
    tr = ObstacleTracker(TrackerParams(max_tracks=10, confirm_hits=1))
    xs = np.arange(50, dtype=float)
    tr.update(0.0, np.column_stack([xs, np.zeros(50)]), np.full(50, 0.1), nowhere)
    assert len(tr) == 10
    assert tr.stats["track_overflow"] == 40


def test_negative_margin_is_refused() -> None:
    with pytest.raises(ValueError):
        ObstacleTracker(safety_margin=-0.1)


def test_a_piece_cut_by_the_view_edge_neither_shrinks_nor_drags_a_track() -> None:
    # a 0.8 m crosser seen whole, then only a small piece of its near side (the rest is beyond the
    # image's edge): the piece is covered by the track, which keeps its size and its motion
    tr = ObstacleTracker(TrackerParams(keep_moving=True))
    v = np.array([0.0, -0.4])
    for k in range(30):
        tr.update(k * DT, [np.array([12.0, 18.0]) + v * k * DT], [0.8], everywhere)
    centre = np.array([12.0, 18.0]) + v * 29 * DT
    assert tr.obstacles().velocity[0] == pytest.approx(v, abs=0.06)
    for k in range(30, 50):
        true = np.array([12.0, 18.0]) + v * k * DT
        piece = true + np.array([-0.45, -0.55])  # inside the true disc, towards the robot
        out = tr.update(k * DT, [piece], [0.1], everywhere, partial=[True])
    assert len(out) == 1
    assert tr.tracks[0].radius == pytest.approx(0.8, abs=0.05)  # not shrunk to the piece
    # reported grown by how far it may have drifted in the 2 s since its last whole detection
    assert float(out.semi_axes[0, 0]) == pytest.approx(tr.tracks[0].radius + tr.params.velocity_error * 2.0)
    true = np.array([12.0, 18.0]) + v * 49 * DT
    assert np.hypot(*(out.center[0] - true)) < 0.15  # coasting at its velocity, not pulled to the piece
    assert out.velocity[0] == pytest.approx(v, abs=0.06)  # still reported moving
    assert np.hypot(*(centre - out.center[0])) > 0.4
    assert tr.stats["partial_detections"] == 20


def test_a_moving_track_not_placed_is_reported_grown_by_its_possible_drift() -> None:
    # predicted at its filtered velocity, whose error nothing corrects while no whole detection
    # places it: the reported circle grows by velocity_error per second unplaced, up to the cap;
    # a static track, and one whose velocity is an echo's range rate (measured anew), do not grow
    p = TrackerParams(velocity_error=0.1, drift_margin_max=0.25)
    tr = ObstacleTracker(p)
    v = np.array([0.3, 0.0])
    for k in range(20):
        tr.update(k * DT, [[0.0, 5.0], np.array([0.0, 0.0]) + v * k * DT], [0.3, 0.5], everywhere)
    radii = {round(t.centre[1]): t.radius for t in tr.tracks}
    grown = []
    for k in range(20, 50):  # out of view: coasting
        out = tr.update(k * DT, np.zeros((0, 2)), np.zeros(0), nowhere)
        moving = int(np.argmax(np.hypot(out.velocity[:, 0], out.velocity[:, 1])))
        grown.append(float(out.semi_axes[moving, 0]) - radii[0])
        assert float(out.semi_axes[1 - moving, 0]) == pytest.approx(radii[5])  # the static one
    assert grown == pytest.approx([min(0.1 * (k + 1) * DT, 0.25) for k in range(30)], abs=1e-9)  # capped at 0.25
    # placed again by a whole detection: no margin
    out = tr.update(5.0, [[0.0, 5.0], v * 5.0], [0.3, 0.5], everywhere)
    assert sorted(out.semi_axes[:, 0]) == pytest.approx(sorted(t.radius for t in tr.tracks))

    hinted = ObstacleTracker(p)
    for k in range(10):  # position-only detections with a range-rate hint: moving at the hint
        out = hinted.update(k * DT, [[2.0, 0.0]], [0.2], nowhere, observe_velocity=[False],
                            velocity_hint=[[-0.4, 0.0]])
    assert out.velocity[0] == pytest.approx([-0.4, 0.0])
    for k in range(10, 15):
        out = hinted.update(k * DT, np.zeros((0, 2)), np.zeros(0), nowhere)
    assert float(out.semi_axes[0, 0]) == pytest.approx(hinted.tracks[0].radius)


def test_a_track_seen_moving_stays_moving_until_its_speed_drops() -> None:
    # seen moving, then detections that carry no velocity (the filter's uncertainty grows):
    # the velocity stays reported; whole detections of a stopped obstacle bring it to 0
    tr = ObstacleTracker(TrackerParams(keep_moving=True))
    v = np.array([0.4, 0.0])
    for k in range(30):
        tr.update(k * DT, [np.array([0.0, 0.0]) + v * k * DT], [0.5], everywhere)
    assert tr.obstacles().velocity[0] == pytest.approx(v, abs=0.05)
    for k in range(30, 60):
        out = tr.update(k * DT, [v * k * DT], [0.5], everywhere, observe_velocity=[False])
    assert out.velocity[0] == pytest.approx(v, abs=0.05)
    stop = v * 59 * DT
    for k in range(60, 120):
        out = tr.update(k * DT, [stop], [0.5], everywhere)
    assert np.all(out.velocity[0] == 0.0)


def test_a_velocity_is_held_while_the_track_is_seen_only_in_pieces() -> None:
    # a 0.8 m crosser at 0.25 m/s seen whole for 2 s (keep_moving off), then only in pieces cut
    # by the image's edge, then not at all: its velocity stays reported for velocity_hold, then
    # it is reported static; with no hold the grown uncertainty reports it static at once (the
    # moving_crossing collisions, sensors mode)
    v = np.array([0.0, -0.25])

    def run(hold: float, pieces: int) -> list[np.ndarray]:
        tr = ObstacleTracker(TrackerParams(keep_moving=False, velocity_hold=hold))
        for k in range(60):  # standing, then starting to move in view
            tr.update(k * DT, [[12.0, 18.0]], [0.8], everywhere)
        start = 60
        for k in range(start, start + 20):
            tr.update(k * DT, [np.array([12.0, 18.0]) + v * (k - start) * DT], [0.8], everywhere)
        assert tr.obstacles().velocity[0] == pytest.approx(v, abs=0.05)
        reported = []
        for k in range(start + 20, start + 20 + pieces):
            true = np.array([12.0, 18.0]) + v * (k - start) * DT
            out = tr.update(k * DT, [true + np.array([-0.4, -0.5])], [0.2], everywhere, partial=[True])
            reported.append(np.asarray(out.velocity[0]))
        for k in range(start + 20 + pieces, start + 80):  # out of every view
            out = tr.update(k * DT, np.zeros((0, 2)), np.zeros(0), nowhere)
            reported.append(np.asarray(out.velocity[0]))
        return reported

    held = run(hold=3.0, pieces=20)
    assert all(r == pytest.approx(v, abs=0.05) for r in held[:29])  # 2.9 s: pieces, then coasting
    assert all(np.all(r == 0.0) for r in held[31:])  # past the hold
    assert all(np.all(r == 0.0) for r in run(hold=0.0, pieces=20)[2:])


def test_a_passing_false_velocity_is_not_kept() -> None:
    # a static obstacle whose detections jump for a few cycles (another fit of it) reads as moving
    # for fewer than keep_moving_after cycles: through detections without velocity information it
    # is reported static once the estimate is uncertain; a track moving for longer keeps it
    def run(jump_cycles: int) -> np.ndarray:
        tr = ObstacleTracker(TrackerParams(keep_moving=True, keep_moving_after=10))
        for k in range(20):
            tr.update(k * DT, [[3.0, 0.0]], [0.5], everywhere)
        for k in range(20, 20 + jump_cycles):
            tr.update(k * DT, [[3.0, 0.06 * (k - 19)]], [0.5], everywhere)
        reported_moving = bool(np.any(tr.obstacles().velocity[0] != 0.0))
        assert reported_moving  # the jump did read as a velocity
        y = 0.06 * jump_cycles
        for k in range(20 + jump_cycles, 60 + jump_cycles):  # the estimate's uncertainty grows
            out = tr.update(k * DT, [[3.0, y]], [0.5], everywhere, observe_velocity=[False])
        return np.asarray(out.velocity[0])

    assert np.all(run(6) == 0.0)
    assert run(25)[1] > 0.3


@pytest.mark.parametrize("truly_moving", [False, True])
def test_a_held_velocity_that_camera_placements_hold_still_is_refuted(truly_moving: bool) -> None:
    # a velocity held by keep_moving (here a false one: the track read as moving for 25 cycles),
    # then whole camera detections that give no velocity (a split cluster's pieces) place the track
    # every cycle: where they hold it still the velocity is dropped after refute_after; where they
    # advance it as predicted it stays; with refutation off (fraction 0) the false one stays
    def run(refute_fraction: float) -> tuple[np.ndarray, int]:
        tr = ObstacleTracker(TrackerParams(keep_moving=True, keep_moving_after=10, refute_fraction=refute_fraction))
        for k in range(20):
            tr.update(k * DT, [[3.0, 0.0]], [0.5], everywhere)
        for k in range(20, 45):
            tr.update(k * DT, [[3.0, 0.06 * (k - 19)]], [0.5], everywhere)
        vy = float(tr.obstacles().velocity[0][1])
        assert vy > 0.3
        y = 0.06 * 25
        for k in range(45, 45 + 40):  # 4 s of placements
            if truly_moving:
                y += vy * DT
            out = tr.update(k * DT, [[3.0, y]], [0.5], everywhere, observe_velocity=[False], located=[True])
        return np.asarray(out.velocity[0]), tr.stats["velocities_refuted"]

    velocity, refuted = run(0.5)
    if truly_moving:
        assert velocity[1] > 0.3 and refuted == 0
    else:
        assert np.all(velocity == 0.0) and refuted == 1
        assert run(0.0)[0][1] > 0.3


def test_a_much_smaller_detection_inside_a_track_is_a_partial_view() -> None:
    # a 0.8 m obstacle, then a fit of only its visible half (0.55 m, centre 0.3 m towards the
    # viewer) on alternate cycles: the track neither shrinks nor jumps nor picks up a velocity
    tr = ObstacleTracker()
    centre = np.array([3.0, 0.0])
    for k in range(20):
        tr.update(k * DT, [centre], [0.8], everywhere)
    for k in range(20, 60):
        half = k % 2 == 1
        out = tr.update(k * DT, [centre - [0.3, 0.0]] if half else [centre], [0.55 if half else 0.8], everywhere)
    assert len(out) == 1
    assert float(out.semi_axes[0, 0]) == pytest.approx(0.8, abs=0.02)
    assert out.center[0] == pytest.approx(centre, abs=0.03)
    assert np.all(out.velocity[0] == 0.0)
    assert tr.stats["covered_detections"] == 20


def _reported_moving_fraction(speed: float, seeds: int = 10, noise: float = 0.04) -> float:
    """Whole detections of a 0.8 m disc at `speed` [m/s] (centre noise `noise` m per axis) at 10 Hz
    for 8 s: the fraction of the cycles after the first 3 s with a reported speed above 0.15 m/s."""
    fractions = []
    for seed in range(seeds):
        rng = np.random.default_rng(seed)
        tr = ObstacleTracker()
        reported = []
        for k in range(80):
            out = tr.update(k * DT, [np.array([3.0, 2.0 - speed * k * DT]) + rng.normal(0.0, noise, 2)], [0.8], everywhere)
            reported.append(float(np.hypot(*out.velocity[0])) if len(out) else 0.0)
        fractions.append(float(np.mean(np.array(reported[30:]) > 0.15)))
    return float(np.mean(fractions))


def test_a_crosser_at_the_significance_threshold_is_reported_moving():
    # the filter's steady-state velocity std is 0.10 m/s, so 2.5 std is 0.25 m/s: the speed of
    # moving_crossing's slower crossers, whose significance flickers from cycle to cycle; with
    # keep_moving_after 10 such a crosser was reported moving in 63 % of the cycles (seeds 0-19),
    # and moving_crossing seed 3 (sensors) drove into one reported standing
    assert _reported_moving_fraction(0.25) >= 0.9
    assert _reported_moving_fraction(0.0) == 0.0  # a static disc under the same noise stays static


def test_a_mapped_track_is_reported_only_while_it_moves() -> None:
    # what a map of static structure keeps (mapped) is not reported twice: a mapped static track is
    # left out; a mapped detection that moves is reported as soon as its velocity is significant
    tr = ObstacleTracker()
    for k in range(10):
        out = tr.update(k * DT, [[3.0, 0.0], [5.0, 0.0]], [0.4, 0.4], everywhere, located=[True, True],
                        mapped=[True, False])
    assert len(out) == 1 and out.center[0] == pytest.approx([5.0, 0.0])
    assert len(tr.still_tracks()[0]) == 2  # both still explain echoes
    for k in range(10, 40):
        out = tr.update(k * DT, [[3.0, 0.4 * (k - 9) * DT]], [0.4], everywhere, located=[True], mapped=[True])
    moving = np.flatnonzero(np.any(out.velocity != 0.0, axis=1))
    assert moving.size == 1 and out.velocity[moving[0]][1] == pytest.approx(0.4, abs=0.1)


@pytest.mark.parametrize("mapped_is_static", [True, False])
def test_a_wall_piece_that_slid_with_the_view_is_static_once_the_map_holds_it(mapped_is_static: bool) -> None:
    # a shelf's end seen first in the open: whole clusters whose centre slides along the shelf at
    # 2 m/s as more of it comes into view give the track a velocity; then the wall map holds the
    # shelf, whose pieces place the track without observing velocity. Without the rule (the
    # control) the held velocity is reported on, and the track is predicted off the shelf's end.
    params = TrackerParams(mapped_is_static=mapped_is_static)
    tr = ObstacleTracker(params)
    for k in range(12):
        out = tr.update(k * DT, [[8.0 - 2.0 * k * DT, 6.5]], [0.3], everywhere, located=[True])
    assert np.hypot(*out.velocity[0]) > 1.0  # the sliding centroid: a false velocity
    out = tr.update(12 * DT, [[5.6, 6.5]], [0.3], everywhere, observe_velocity=[False], located=[True], mapped=[True])
    speed = float(np.hypot(*out.velocity[0])) if len(out) else 0.0
    assert (speed == 0.0) == mapped_is_static


def test_a_coasting_track_on_mapped_structure_is_settled() -> None:
    # the same false velocity, the track no longer detected (coasting along the shelf at its held
    # velocity): settle_on with the map's cells (here the shelf's line y = 6.5) makes it static;
    # a crosser in the open, its centre off the structure, is left moving
    on_shelf = lambda c: np.abs(c[:, 1] - 6.5) < 0.1  # noqa: E731
    for y, settled in ((6.5, True), (3.0, False)):
        tr = ObstacleTracker()
        for k in range(12):
            tr.update(k * DT, [[8.0 - 2.0 * k * DT, y]], [0.3], everywhere, located=[True])
        out = tr.update(12 * DT, np.zeros((0, 2)), np.zeros(0), everywhere)
        assert np.hypot(*out.velocity[0]) > 1.0
        assert tr.settle_on(on_shelf) == int(settled)
        assert (float(np.hypot(*tr.obstacles().velocity[0])) == 0.0) == settled
