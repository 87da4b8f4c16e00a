"""The perception pipeline on synthetic input: ultrasonic arcs, camera floor points, fusion,
velocities, forgetting and memory, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hal.ultrasonic import paper_layout
from robotd.perception.camera_obstacles import CameraDetection
from robotd.perception.pipeline import PerceptionParams, PerceptionPipeline
from robotd.perception.tracker import TrackerParams
from robotd.planning.obstacles import ObstacleSet

DT = 0.1
NONE = {"front_left": math.inf, "front_right": math.inf, "left": math.inf, "right": math.inf}


def pipeline(**kw: object) -> PerceptionPipeline:
    return PerceptionPipeline(PerceptionParams(**kw), sensors=paper_layout())


def near_side(centre: tuple[float, float], radius: float, viewpoint: tuple[float, float], n: int = 31) -> np.ndarray:
    """Floor points on the half of a circle that faces the viewpoint (what a camera sees)."""
    c = np.asarray(centre, dtype=float)
    towards = math.atan2(viewpoint[1] - c[1], viewpoint[0] - c[0])
    a = towards + np.linspace(-math.radians(70), math.radians(70), n)
    return c + radius * np.column_stack([np.cos(a), np.sin(a)])


def fan(origin: tuple[float, float], heading: float, reach: float = 5.0, half: float = math.radians(60)) -> np.ndarray:
    """A camera's free-floor polygon: a fan from the origin (no obstacle cut-outs)."""
    a = heading + np.linspace(-half, half, 17)
    return np.vstack([origin, np.column_stack([origin[0] + reach * np.cos(a), origin[1] + reach * np.sin(a)])])


def covered(points: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> bool:
    d = np.hypot(points[:, None, 0] - centres[None, :, 0], points[:, None, 1] - centres[None, :, 1])
    return bool((d <= radii[None, :] + 1e-9).any(axis=1).all())


def test_ultrasonic_echo_alone_becomes_a_static_obstacle_covering_the_arcs() -> None:
    pp = pipeline()
    readings = {**NONE, "front_left": 1.5, "front_right": 1.5}
    assert len(pp.update(0.0, [0.0, 0.0, 0.0], readings)) == 0  # not confirmed yet
    out = pp.update(DT, [0.0, 0.0, 0.0], readings)
    assert len(out) >= 1
    assert np.all(out.velocity == 0.0)
    arcs = pp.last.ultrasonic_points
    assert arcs.shape == (18, 2)
    assert covered(arcs, out.center, out.semi_axes[:, 0])
    assert not pp.last.observe_velocity.any()


def test_a_wall_sliding_past_a_side_sensor_has_no_velocity() -> None:
    # driving along +x at 0.5 m/s, a wall at y = 1.2 on the left: the left sensor (y = 0.2 on the
    # body) reads 1.0 m every cycle; the arc moves with the robot, the wall does not
    pp = pipeline()
    for k in range(40):
        out = pp.update(k * DT, [0.05 * k, 0.0, 0.0], {**NONE, "left": 1.0})
        assert np.all(out.velocity == 0.0)
    assert len(out) >= 1
    assert np.all(np.abs(out.center[:, 1] - 1.2) < 0.1)


def test_camera_obstacle_moving_across_gets_its_velocity() -> None:
    pp = pipeline()
    v = np.array([0.0, 0.4])
    truth = np.array([3.0, -1.0])
    view = (0.25, 0.0)
    for k in range(40):
        c = truth + v * k * DT
        out = pp.update(k * DT, [0.0, 0.0, 0.0], NONE, near_side(tuple(c), 0.3, view),
                        camera_visible=fan(view, 0.0), camera_viewpoint=view)
    assert len(out) == 1
    assert out.velocity[0] == pytest.approx(v, abs=0.1)
    assert out.center[0] == pytest.approx(truth + v * 3.9, abs=0.1)
    assert out.semi_axes[0, 0] == pytest.approx(0.3, abs=0.05)  # no margin by default: the planner adds it
    assert pp.last.observe_velocity.all()


# an obstacle of radius 0.3 centred 2.0 m ahead of the front sensors, which echo at its face,
# and what the camera (at VIEW, looking along +x) sees of it
VIEW = (0.25, 0.0)
DISC_AHEAD = (2.375, 0.0)
DISC_ECHOES = {**NONE, "front_left": 1.71, "front_right": 1.71}


def with_camera(pp: PerceptionPipeline, t: float, readings: dict[str, float]) -> ObstacleSet:
    """One cycle of the robot at the origin with a camera frame of the disc ahead."""
    return pp.update(t, [0.0, 0.0, 0.0], readings, near_side(DISC_AHEAD, 0.3, VIEW),
                     camera_visible=fan(VIEW, 0.0), camera_viewpoint=VIEW)


def test_arcs_the_camera_explains_are_dropped() -> None:
    pp = pipeline()
    truth, readings = DISC_AHEAD, DISC_ECHOES
    for k in range(3):
        out = with_camera(pp, k * DT, readings)
    assert pp.last.dropped_arcs.tolist() == [True, True, False, False]
    assert pp.last.ultrasonic_points.shape == (0, 2)
    assert len(out) == 1
    assert out.center[0] == pytest.approx(truth, abs=0.1)
    # without the camera the same echoes make (wider) obstacles of their own, which explain
    # the same echoes from then on
    alone = pipeline()
    out = alone.update(0.0, [0.0, 0.0, 0.0], readings)
    arcs = alone.last.ultrasonic_points
    assert arcs.shape == (18, 2)
    for k in range(1, 4):
        out = alone.update(k * DT, [0.0, 0.0, 0.0], readings)
    assert covered(arcs, out.center, out.semi_axes[:, 0])
    assert alone.last.dropped_arcs.tolist() == [True, True, False, False]


def test_between_camera_frames_the_located_track_explains_the_arcs() -> None:
    # the camera runs at half the loop's rate: in the cycles without a frame, the echoes of the
    # obstacle it located are its track's, not new obstacles as wide as the cones
    pp = pipeline()
    truth, readings = DISC_AHEAD, DISC_ECHOES
    for k in range(8):
        if k % 2 == 0 or k < 2:  # two frames in a row confirm the track
            out = with_camera(pp, k * DT, readings)
        else:
            out = pp.update(k * DT, [0.0, 0.0, 0.0], readings)
            assert pp.last.dropped_arcs.tolist() == [True, True, False, False]
            assert pp.last.centres.shape == (0, 2)
    assert len(out) == 1 and out.center[0] == pytest.approx(truth, abs=0.1)
    assert pp.stats["arcs_explained_by_tracks"] == 6
    # an echo the track does not account for (something nearer) still makes an obstacle
    for k in range(8, 10):
        out = pp.update(k * DT, [0.0, 0.0, 0.0], {**readings, "front_left": 1.0})
    assert pp.last.dropped_arcs.tolist() == [False, True, False, False]
    assert len(out) > 1


def _sonar(pp: PerceptionPipeline, pose: list[float], discs: list[tuple[float, float, float]]) -> dict[str, float]:
    """Every sensor's echo from discs (x, y, r) by casting 601 rays across its cone (inf: none in range)."""
    out = {}
    for name, (sx, sy, yaw), half, top in zip(pp.array.names, pp.array.sensor_poses(pose), pp.array.half_angles,
                                              pp.array.max_range, strict=True):
        a = yaw + np.linspace(-half, half, 601)
        best = math.inf
        for cx, cy, r in discs:
            rel = np.array([cx - sx, cy - sy])
            b = np.cos(a) * rel[0] + np.sin(a) * rel[1]
            disc = b * b - (rel @ rel - r * r)
            t = b - np.sqrt(np.where(disc >= 0, disc, np.nan))
            hit = t[np.isfinite(t) & (t >= 0)]
            best = min(best, float(hit.min()) if hit.size else math.inf)
        out[name] = best if best <= top else math.inf
    return out


def _spread(out: ObstacleSet, centre: tuple[float, float]) -> float:
    return float(np.max(np.hypot(out.center[:, 0] - centre[0], out.center[:, 1] - centre[1]) + out.semi_axes[:, 0]))


def test_turning_in_front_of_a_disc_does_not_smear_its_arc() -> None:
    # ultrasound only: a disc 2.5 m ahead; standing, the front arcs cover the cones at its range;
    # turning in place by 0.5 rad, every new echo is the disc's track seen again, not a new arc
    disc = (2.5, 0.0, 0.3)
    pp = pipeline()
    for k in range(5):
        out = pp.update(k * DT, [0.0, 0.0, 0.0], _sonar(pp, [0.0, 0.0, 0.0], [disc]))
    standing = _spread(out, disc[:2])
    for k in range(5, 16):
        yaw = 0.05 * (k - 4)
        out = pp.update(k * DT, [0.0, 0.0, yaw], _sonar(pp, [0.0, 0.0, yaw], [disc]))
    assert pp.stats["arcs_explained_by_tracks"] > 0
    assert _spread(out, disc[:2]) <= standing + 0.05, (standing, _spread(out, disc[:2]))
    # a second disc nearer in the cone is no track's echo: it is perceived
    near = (1.2, 0.25, 0.2)
    for k in range(16, 19):
        out = pp.update(k * DT, [0.0, 0.0, 0.5], _sonar(pp, [0.0, 0.0, 0.5], [disc, near]))
    assert np.min(np.hypot(out.center[:, 0] - near[0], out.center[:, 1] - near[1])) < 0.3


def test_an_explained_echo_keeps_its_track_alive() -> None:
    # a wall seen only by the left sensor, robot standing: the echo is the track's every cycle
    # (no new arc) and the track outlives max_age, as long as the echo goes on
    pp = pipeline(tracker=TrackerParams(max_age=1.0))
    for k in range(40):
        out = pp.update(k * DT, [0.0, 0.0, 0.0], {**NONE, "left": 1.0})
    assert len(out) >= 1 and pp.tracker.stats["refreshed"] > 0
    assert np.all(np.abs(out.center[:, 1] - 1.2) < 0.15)


def test_camera_forgets_what_it_no_longer_sees_where_it_looks() -> None:
    pp = pipeline(tracker=TrackerParams(miss_limit=3))
    view = (0.25, 0.0)
    cam = near_side((3.0, 0.0), 0.3, view)
    for k in range(5):
        pp.update(k * DT, [0.0, 0.0, 0.0], NONE, cam, camera_visible=fan(view, 0.0), camera_viewpoint=view)
    counts = [
        len(pp.update((5 + k) * DT, [0.0, 0.0, 0.0], NONE, np.zeros((0, 2)), camera_visible=fan(view, 0.0)))
        for k in range(4)
    ]
    assert counts == [1, 1, 0, 0]


def test_what_the_camera_no_longer_looks_at_is_remembered() -> None:
    pp = pipeline()
    view = (0.25, 0.0)
    cam = near_side((3.0, 0.0), 0.3, view)
    for k in range(5):
        pp.update(k * DT, [0.0, 0.0, 0.0], NONE, cam, camera_visible=fan(view, 0.0), camera_viewpoint=view)
    # the robot turned around: the camera looks along -x and sees nothing there, the obstacle is
    # behind it where no sensor looks (had it turned left, the right sensor would look at it)
    for k in range(5, 30):
        out = pp.update(k * DT, [0.0, 0.0, math.pi], NONE, np.zeros((0, 2)),
                        camera_visible=fan((-0.25, 0.0), math.pi))
    assert len(out) == 1
    assert out.center[0] == pytest.approx([3.0, 0.0], abs=0.1)


def test_camera_down_forgets_nothing() -> None:
    pp = pipeline()
    view = (0.25, 0.0)
    for k in range(5):
        pp.update(k * DT, [0.0, 0.0, 0.0], NONE, near_side((3.0, 0.0), 0.3, view), camera_visible=fan(view, 0.0))
    for k in range(5, 20):
        out = pp.update(k * DT, [0.0, 0.0, 0.0], NONE, None, camera_visible=fan(view, 0.0))  # no camera
    assert len(out) == 1


@pytest.mark.parametrize(
    ("after", "sources", "kept"),
    [
        (2.5, 2, False),  # an echo beyond the track: the cone short of it is free, the track goes
        (math.nan, 2, True),  # no information forgets nothing
        (math.inf, 2, True),  # one 'far' sensor alone (stuck far?) never erases a track
        (math.inf, 1, False),  # ... unless the configuration trusts a single 'far' cone
    ],
)
def test_ultrasonic_free_space_forgets_only_with_agreement(after: float, sources: int, kept: bool) -> None:
    pp = pipeline(far_clear_sources=sources)
    for k in range(5):
        pp.update(k * DT, [0.0, 0.0, 0.0], {**NONE, "left": 1.0})
    for k in range(5, 10):
        out = pp.update(k * DT, [0.0, 0.0, 0.0], {**NONE, "left": after})
    near = np.hypot(out.center[:, 0], out.center[:, 1] - 0.2) < 1.5  # the tracks of the 1 m echo
    assert bool(near.any()) == kept
    if math.isinf(after) and kept:
        assert pp.stats["far_clear_unconfirmed"] > 0  # the refused clearing is counted


def test_stuck_far_sensor_does_not_erase_but_the_camera_does() -> None:
    pp = pipeline()
    for k in range(5):
        pp.update(k * DT, [0.0, 0.0, 0.0], {**NONE, "front_left": 2.0})
    assert len(pp.tracker.obstacles()) > 0
    for k in range(5, 10):  # the sensor says 'far' (stuck?), nothing else looks: kept
        out = pp.update(k * DT, [0.0, 0.0, 0.0], NONE)
    assert len(out) > 0
    for k in range(10, 15):  # the camera sees the place free: gone
        out = pp.update(k * DT, [0.0, 0.0, 0.0], NONE, np.zeros((0, 2)), camera_visible=fan((0.25, 0.0), 0.0))
    assert len(out) == 0


def test_camera_contradicting_a_far_sensor_doubts_it() -> None:
    pp = pipeline()
    view = (0.25, 0.0)
    obstacle = near_side((2.0, 0.2), 0.3, view)  # in front_left's cone, well within range
    for k in range(2):
        pp.update(k * DT, [0.0, 0.0, 0.0], NONE, obstacle, camera_visible=fan(view, 0.0))
    assert pp.doubts == {}  # not yet: a few cycles in a row are needed
    for k in range(2, 5):
        pp.update(k * DT, [0.0, 0.0, 0.0], NONE, obstacle, camera_visible=fan(view, 0.0))
    assert "front_left" in pp.doubts and "nothing in range" in pp.doubts["front_left"]
    assert "left" not in pp.doubts and "right" not in pp.doubts
    pp.update(0.5, [0.0, 0.0, 0.0], {**NONE, "front_left": 1.35}, obstacle, camera_visible=fan(view, 0.0))
    assert "front_left" not in pp.doubts  # the sensor agrees again


def test_extra_margin_is_added_to_fitted_radii() -> None:
    readings = {**NONE, "left": 1.0}
    for margin in (0.0, 0.2):
        pp = PerceptionPipeline(PerceptionParams(safety_margin=margin), sensors=paper_layout())
        for k in range(2):
            out = pp.update(k * DT, [0.0, 0.0, 0.0], readings)
        fitted = pp.tracker.tracks[0].radius
        assert float(out.semi_axes[0, 0]) == pytest.approx(fitted + margin)


def test_bad_input_is_counted_not_raised() -> None:
    pp = pipeline()
    view = (0.25, 0.0)
    cam = near_side((3.0, 0.0), 0.3, view)
    for k in range(3):
        pp.update(k * DT, [0.0, 0.0, 0.0], NONE, cam, camera_visible=fan(view, 0.0))
    out = pp.update(0.3, [np.nan, 0.0, 0.0], NONE, cam)
    assert pp.stats["bad_pose"] == 1 and len(out) == 1  # coasts
    pp.update(0.4, [0.0, 0.0], NONE)  # too short
    assert pp.stats["bad_pose"] == 2
    pp.update(0.5, [0.0, 0.0, 0.0], {**NONE, "rear": 1.0, "left": "near"})  # type: ignore[dict-item]
    assert pp.stats["unknown_sensor"] == 1
    noisy = np.vstack([cam, [[np.nan, 1.0], [np.inf, 0.0]]])
    pp.update(0.6, [0.0, 0.0, 0.0], NONE, noisy, camera_visible=fan(view, 0.0), camera_viewpoint=[np.nan, 0.0])
    assert pp.stats["dropped_camera_points"] == 2
    assert pp.stats["bad_camera_viewpoint"] == 1
    pp.update(0.7, [0.0, 0.0, 0.0], NONE, "garbage", camera_visible=[[0, 0], [1, 1], [1, 0], [0, 1]])  # type: ignore[arg-type]
    assert pp.stats["bad_camera_points"] == 1
    assert pp.stats["invalid_camera_visible"] == 1  # a bow-tie polygon is repaired
    out = pp.update(0.8, [0.0, 0.0, 0.0], None, cam)
    assert out.is_finite() and len(out) == 1


def test_update_with_a_camera_detection() -> None:
    pp = pipeline()
    view = np.array([0.25, 0.0])
    det = CameraDetection(points=near_side((3.0, 0.0), 0.3, tuple(view)), visible=fan(tuple(view), 0.0),
                          camera_xy=view)
    for k in range(3):
        out = pp.update_with_detection(k * DT, [0.0, 0.0, 0.0], NONE, det)
    assert len(out) == 1 and out.center[0] == pytest.approx([3.0, 0.0], abs=0.1)
    pp.update_with_detection(0.3, [0.0, 0.0, 0.0], NONE, CameraDetection(reason="frame of shape None"))
    assert pp.stats["camera_rejected"] == 1
    assert len(pp.tracker.obstacles()) == 1  # a rejected frame forgets nothing


def test_pieces_of_a_split_wall_get_no_velocity() -> None:
    # the camera sees a 3 m stretch of a long wall at x = 4 whose visible window slides along it
    # (the robot turning), next to a compact obstacle moving across at 0.4 m/s
    pp = pipeline()
    view = (0.25, 0.0)
    for k in range(40):
        t = k * DT
        wall = np.column_stack([np.full(61, 4.0), np.linspace(-1.5, 1.5, 61) + 0.3 * t])
        mover = near_side((2.5, -1.5 + 0.4 * t), 0.25, view)
        out = pp.update(t, [0.0, 0.0, 0.0], NONE, np.vstack([wall, mover]),
                        camera_visible=fan(view, 0.0), camera_viewpoint=view)
    on_wall = np.abs(out.center[:, 0] - 4.0) < 0.3
    assert on_wall.sum() >= 2  # split into pieces
    assert np.all(out.velocity[on_wall] == 0.0)
    moving = ~on_wall
    assert moving.sum() == 1
    assert out.velocity[moving][0] == pytest.approx([0.0, 0.4], abs=0.1)


@pytest.mark.parametrize(
    ("key", "value"),
    [("safety_margin", math.inf), ("free_space_margin", math.nan), ("camera_explains_tolerance", 1e308),
     ("ultrasonic_max_circle_radius", 1e9)],
)
def test_perception_config_refuses_non_finite_and_absurd_values(key: str, value: float) -> None:
    from pydantic import ValidationError

    with pytest.raises(ValidationError, match=key):
        PerceptionParams(**{key: value})


def test_a_crosser_cut_by_the_image_edge_keeps_its_size_place_and_velocity() -> None:
    # a 0.8 m crosser seen whole while it approaches, then only the sliver of it left inside the
    # view's edge (the camera flags those contacts): the sliver's small circle must not become
    # the obstacle, nor stop it
    pp = pipeline(tracker=TrackerParams(keep_moving=True))
    v = np.array([0.0, -0.4])
    start = np.array([3.0, 2.0])
    view = (0.25, 0.0)
    for k in range(30):
        c = start + v * k * DT
        out = pp.update(k * DT, [0.0, 0.0, 0.0], NONE, near_side(tuple(c), 0.8, view),
                        camera_visible=fan(view, 0.0), camera_viewpoint=view)
    assert out.velocity[0] == pytest.approx(v, abs=0.1)
    before = out.center[0].copy()  # the whole-view fit's own bias stays; the cut must add nothing
    for k in range(30, 40):
        c = start + v * k * DT
        sliver = near_side(tuple(c), 0.8, view)[:4]  # the few contacts left at the image's side
        out = pp.update(k * DT, [0.0, 0.0, 0.0], NONE, sliver, camera_visible=fan(view, 0.0),
                        camera_viewpoint=view, camera_edge=np.ones(len(sliver), dtype=bool))
    big = int(np.argmax(out.semi_axes[:, 0]))
    size = max(t.radius for t in pp.tracker.tracks if t.confirmed)
    assert size == pytest.approx(0.8, abs=0.1)
    # reported grown by how far it may have drifted since the last whole view, 1 s before
    drift = pp.tracker.params.velocity_error * 1.0
    assert out.semi_axes[big, 0] == pytest.approx(size + drift + pp.tracker.safety_margin, abs=0.01)
    assert np.hypot(*(out.center[big] - (before + v * 1.0))) < 0.15  # coasting on, not pulled to the sliver
    assert np.hypot(*(out.center[big] - sliver.mean(axis=0))) > 0.5
    assert out.velocity[big] == pytest.approx(v, abs=0.1)
    assert pp.stats["camera_cut_circles"] >= 10


@pytest.mark.parametrize("placing", [True, False])
def test_a_moving_track_seen_only_in_pieces_is_placed_by_their_points(placing: bool) -> None:
    # a 0.8 m crosser seen whole while it approaches, then only in pieces cut by the image's edge
    # while it veers (0.25 m/s sideways, which the tracker cannot know): a piece's own circle
    # only bounds the obstacle, but the track's radius is known, so the piece's contacts inside
    # the image place it (the contacts on the image's border are where the view ends, not the
    # obstacle's surface). Without that (piece_fit_min_points out of reach) it coasts off.
    pp = pipeline(tracker=TrackerParams(keep_moving=True), **({} if placing else {"piece_fit_min_points": 1000}))
    view = (0.25, 0.0)
    c = np.array([3.0, 2.0])
    for k in range(30):
        c = c + np.array([0.0, -0.4]) * DT
        pp.update(k * DT, [0.0, 0.0, 0.0], NONE, near_side(tuple(c), 0.8, view),
                  camera_visible=fan(view, 0.0), camera_viewpoint=view)
    for k in range(30, 50):
        c = c + np.array([0.25, -0.4]) * DT
        arc = near_side(tuple(c), 0.8, view)[:12]
        border = arc[-1] + np.column_stack([np.linspace(0.1, 0.3, 3), np.zeros(3)])  # along the image's edge
        points = np.vstack([arc, border])
        edge = np.r_[np.zeros(len(arc), dtype=bool), np.ones(len(border), dtype=bool)]
        out = pp.update(k * DT, [0.0, 0.0, 0.0], NONE, points, camera_visible=fan(view, 0.0),
                        camera_viewpoint=view, camera_edge=edge)
    big = int(np.argmax(out.semi_axes[:, 0]))
    error = float(np.hypot(*(out.center[big] - c)))
    if placing:
        assert pp.stats["pieces_placed"] >= 15
        assert error < 0.15  # the whole views' radius bias remains
    else:
        assert pp.stats["pieces_placed"] == 0
        assert error > 0.3
