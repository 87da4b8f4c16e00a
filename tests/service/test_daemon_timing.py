"""The loop's absolute schedule and its cycle statistics (pure; times are given, not measured)."""

from __future__ import annotations

import pytest

from robotd.service.loop_timing import CycleSchedule, LoopStats


def test_slots_stay_on_the_grid_without_drift() -> None:
    s = CycleSchedule(start=100.0, period=0.1, max_lateness=0.5)
    for _ in range(1, 1001):
        # each cycle ends a little late, but never by half a period: no slot is skipped
        assert s.advance(s.due + 0.04) == 0
    assert s.due == pytest.approx(100.0 + 1000 * 0.1, abs=1e-9)


def test_a_long_cycle_skips_the_slots_it_overran_and_counts_them() -> None:
    s = CycleSchedule(start=0.0, period=0.1, max_lateness=0.5)
    assert s.advance(0.37) == 3  # slots 0.1, 0.2, 0.3 are more than 50 ms late: skipped
    assert s.due == pytest.approx(0.4)
    assert s.advance(0.44) == 0  # slot 0.5 is in the future
    assert s.due == pytest.approx(0.5)
    assert s.advance(0.83) == 2  # 0.6 and 0.7 skipped; 0.8 is only 30 ms late: it runs now
    assert s.due == pytest.approx(0.8)


def test_slightly_late_slots_still_run() -> None:
    s = CycleSchedule(start=0.0, period=0.1, max_lateness=0.5)
    assert s.advance(0.14) == 0  # slot 0.1 is 40 ms late: run it now
    assert s.due == pytest.approx(0.1)


def test_stats_count_overruns_and_deadline_misses_separately() -> None:
    st = LoopStats(period=0.1, deadline=0.1)
    r1 = st.record(slot=0.0, started=0.0, ended=0.02, step_ms=10.0)
    r2 = st.record(slot=0.1, started=0.19, ended=0.21, step_ms=15.0)  # started late: misses, no overrun
    r3 = st.record(slot=0.3, started=0.3, ended=0.45, step_ms=140.0)  # ran long: both
    assert (r1.deadline_missed, r1.overran) == (False, False)
    assert (r2.deadline_missed, r2.overran) == (True, False)
    assert (r3.deadline_missed, r3.overran) == (True, True)
    assert (st.cycles, st.overruns, st.deadline_misses) == (3, 1, 2)
    assert st.max_cycle_ms == pytest.approx(150.0)
    assert st.step_ms(50) == pytest.approx(15.0)
    c = st.counters()
    assert c["cycles"] == 3 and c["overruns"] == 1 and c["deadline_misses"] == 2
    assert c["step_us_p50"] == 15000
    st.skipped(2)
    assert st.counters()["skipped_slots"] == 2


def test_the_step_without_plan_adoption_is_kept_apart() -> None:
    st = LoopStats(period=0.1, deadline=0.1)
    for i in range(100):  # every tenth step adopted a new global plan and took 40 ms more
        adopted = i % 10 == 0
        st.record(slot=i * 0.1, started=i * 0.1, ended=i * 0.1 + 0.05, step_ms=45.0 if adopted else 5.0, adopted=adopted)
    assert st.step_ms(99) == pytest.approx(45.0)
    assert st.step_ms_without_adoption(99) == pytest.approx(5.0) and st.adopting_cycles == 10
    c = st.counters()
    assert c["step_without_adoption_us_p99"] == 5000 and c["step_us_p99"] == 45000 and c["adopting_cycles"] == 10


def test_percentiles_use_a_bounded_window_and_ignore_bad_steps() -> None:
    st = LoopStats(period=0.1, deadline=0.1, window=10)
    assert st.step_ms(50) is None and st.cycle_ms(99) is None
    for i in range(100):
        st.record(slot=i * 0.1, started=i * 0.1, ended=i * 0.1 + 0.001, step_ms=float(i))
    assert st.step_ms(0) == pytest.approx(90.0)  # only the last 10 are kept
    st.record(slot=10.0, started=10.0, ended=10.001, step_ms=float("nan"))
    assert st.step_ms(0) == pytest.approx(0.0)


def test_loop_gc_moves_collections_into_the_slack_and_restores_the_interpreter() -> None:
    import gc
    import sys

    from robotd.service.loop_gc import FULL_EVERY, MAX_SKIPS, MIDDLE_EVERY, SWITCH_INTERVAL, LoopGc

    was_enabled, interval = gc.isenabled(), sys.getswitchinterval()
    lg = LoopGc(min_slack=0.02)
    lg.start()
    try:
        assert not gc.isenabled()  # no automatic collection inside a cycle
        assert gc.get_freeze_count() > 0  # the start-up heap is frozen
        assert sys.getswitchinterval() == pytest.approx(SWITCH_INTERVAL)
        seen: list[int] = []

        def on_gc(phase: str, info: dict) -> None:
            if phase == "start":
                seen.append(info["generation"])

        gc.callbacks.append(on_gc)
        try:
            for _ in range(FULL_EVERY):
                lg.after_cycle(slack=0.05)
            assert seen.count(2) == 1 and seen.count(1) == FULL_EVERY // MIDDLE_EVERY - 1
            assert lg.collections == FULL_EVERY and lg.skipped == 0
            seen.clear()
            for _ in range(MAX_SKIPS):  # a late loop: nothing collected in the cycle ...
                lg.after_cycle(slack=0.001)
            assert seen == [] and lg.skipped == MAX_SKIPS
            lg.after_cycle(slack=0.001)  # ... until MAX_SKIPS in a row: then the owed generation
            assert seen == [1]
        finally:
            gc.callbacks.remove(on_gc)
    finally:
        lg.close()
    assert gc.isenabled() == was_enabled
    assert gc.get_freeze_count() == 0
    assert sys.getswitchinterval() == pytest.approx(interval)
