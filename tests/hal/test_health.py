"""hal.health: states, degradation by checks and by rejection rates."""

from __future__ import annotations

from hal.health import Health, HealthState, RateWindow


def test_states_in_order_of_precedence() -> None:
    h = Health("camera", stale_after=0.5)
    assert h.state(0.0) == HealthState.DOWN
    h.mark_update(0.0)
    assert h.state(0.1) == HealthState.OK and h.state(0.1) == "ok"
    h.set_degraded("frozen", "stuck at 0.6 m")
    assert h.state(0.1) == HealthState.DEGRADED
    assert h.state(1.0) == HealthState.STALE  # no fresh data beats doubted data
    h.set_fault("port gone")
    assert h.state(0.1) == HealthState.FAULT
    h.clear_fault()
    h.clear_degraded("frozen")
    assert h.state(0.1) == HealthState.OK


def test_rejected_frames_degrade_health_with_a_reason() -> None:
    h = Health("camera", stale_after=0.5)
    t = 0.0
    for _ in range(10):
        h.mark_update(t)
        h.judge(False, "frame of shape (480, 640, 3) is not a 1080x1920x3 uint8 BGR image", now=t)
        t += 1 / 30
    assert h.state(t) == HealthState.DEGRADED  # fresh frames, all rejected: never "ok"
    snap = h.snapshot(t)
    assert snap["state"] == "degraded" and "1080x1920" in snap["degraded"]
    assert snap["counters"]["rejected"] == 10
    for _ in range(90):  # good frames again: the window's rejection ratio falls
        h.mark_update(t)
        h.judge(True, now=t)
        t += 1 / 30
    assert h.state(t) == HealthState.OK


def test_occasional_rejections_do_not_degrade() -> None:
    h = Health("camera", stale_after=0.5)
    t = 0.0
    for k in range(60):
        h.mark_update(t)
        h.judge(k % 10 != 0, "blurred", now=t)
        t += 1 / 30
    assert h.state(t) == HealthState.OK


def test_rate_window_forgets_old_batches_and_bounds_its_memory() -> None:
    w = RateWindow(window=1.0, min_samples=2, max_entries=10)
    w.add(0.0, 5, 10)
    assert w.ratio(0.5) == 0.5
    assert w.ratio(2.0) == 0.0
    for _ in range(100):
        w.add(3.0, 1, 1)
    assert w.counts(3.0) == (10, 10)
