"""hal.camera reading the camera twin's MJPEG stream through cv2.VideoCapture over real HTTP on
127.0.0.1, with the stream's faults switched at run time."""

from __future__ import annotations

import time

import numpy as np
import pytest
from pydantic import ValidationError

from firmware_sim.camera.renderer import SceneView
from firmware_sim.camera.twin import CameraTwin, CameraTwinParams
from hal.camera import CameraConfig, CameraDriver

DEADLINE = 20.0  # generous: a wait that ends early on success, never a timing assertion


def wait_until(pred, timeout=DEADLINE, step=0.02) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(step)
    return bool(pred())


def scene() -> SceneView:
    box = np.array([[2.0, -0.3], [2.5, -0.3], [2.5, 0.3], [2.0, 0.3]])
    return SceneView([box], [0.5], np.zeros(3), (-5.0, -5.0, 10.0, 5.0))


@pytest.fixture
def twin():
    t = CameraTwin(scene, CameraTwinParams(fps=15))
    t.start()
    yield t
    t.stop()


def fast_config(url: str, **kw) -> CameraConfig:
    base = dict(source=url, backend="ffmpeg", open_timeout=2.0, read_timeout=0.6, stale_after=0.4,
                stall_timeout=0.8, reopen_backoff_initial=0.05, reopen_backoff_max=0.4)
    base.update(kw)
    return CameraConfig(**base)


@pytest.fixture
def driver(twin):
    d = CameraDriver(fast_config(twin.url))
    d.start()
    yield d
    assert d.stop()


def test_frames_arrive_with_sequence_and_time(driver, twin):
    assert wait_until(lambda: driver.latest() is not None)
    first = driver.latest()
    assert first.image.shape == (240, 320, 3) and first.image.dtype == np.uint8
    assert wait_until(lambda: driver.latest().seq > first.seq)
    second = driver.latest()
    assert second.t_mono >= first.t_mono and second.t_ns >= first.t_ns
    assert driver.health.state() == "ok"
    snap = driver.snapshot()
    assert snap["open"] and snap["counters"]["updates"] >= 2 and snap["fault"] is None


def test_only_the_newest_frame_is_kept(driver):
    assert wait_until(lambda: driver.latest() is not None)
    taken = driver.latest()
    # nobody takes frames for a while: the ones replaced unseen are counted as dropped
    assert wait_until(lambda: driver.health.counters["frames_dropped"] >= 3)
    newest = driver.latest()
    assert newest.seq >= taken.seq + 4
    assert driver.latest() is newest or driver.latest().seq > newest.seq


def test_frozen_stream_goes_stale_and_is_reopened_with_back_off(driver, twin):
    assert wait_until(lambda: driver.health.state() == "ok")
    twin.set_fault("frozen")
    assert wait_until(lambda: driver.health.counters["frozen_frames"] >= 3)
    assert wait_until(lambda: driver.health.state() == "stale")
    seq_frozen = driver.latest().seq
    assert wait_until(lambda: driver.health.counters["stall_reopens"] >= 2)
    assert wait_until(lambda: driver.health.counters["reopen_attempts"] >= 2)
    assert driver.snapshot()["backoff_s"] > driver.config.reopen_backoff_initial
    assert driver.latest().seq <= seq_frozen + 1  # nothing new was published while frozen
    twin.set_fault("none")
    assert wait_until(lambda: driver.health.state() == "ok" and driver.latest().seq > seq_frozen + 1)
    assert driver.snapshot()["backoff_s"] == pytest.approx(driver.config.reopen_backoff_initial)


def test_lost_stream_faults_then_recovers(driver, twin):
    assert wait_until(lambda: driver.health.state() == "ok")
    twin.set_fault("lost")
    assert wait_until(lambda: driver.health.counters["read_failures"] >= 1)
    assert wait_until(lambda: driver.health.counters["open_failures"] >= 3)
    assert driver.health.state() == "fault"
    assert twin.url.split("/stream")[0] in driver.health.fault
    assert driver.snapshot()["backoff_s"] > driver.config.reopen_backoff_initial
    seq = driver.latest().seq
    twin.set_fault("none")
    assert wait_until(lambda: driver.health.state() == "ok" and driver.latest().seq > seq)
    assert driver.health.fault is None


def test_stalled_stream_times_out_and_is_reopened(driver, twin):
    assert wait_until(lambda: driver.health.state() == "ok")
    twin.set_fault("stalled")
    assert wait_until(lambda: driver.health.state() == "stale")
    assert wait_until(lambda: driver.health.counters["read_failures"] + driver.health.counters["stall_reopens"] >= 1)
    seq = driver.latest().seq
    twin.set_fault("none")
    assert wait_until(lambda: driver.health.state() == "ok" and driver.latest().seq > seq)


def test_unopenable_source_is_a_fault_and_stop_still_returns(tmp_path):
    missing = tmp_path / "no-such-video.avi"
    d = CameraDriver(fast_config(str(missing), backend="any"))
    d.start()
    d.start()  # idempotent
    try:
        assert wait_until(lambda: d.health.counters["open_failures"] >= 2)
        assert d.health.state() == "fault" and str(missing) in d.health.fault
        assert d.latest() is None
    finally:
        assert d.stop()
        assert d.stop()  # idempotent
    assert not d.running


def test_config_validation():
    assert CameraConfig(source="2").source == 2
    assert CameraConfig(source="http://127.0.0.1:1/stream").source == "http://127.0.0.1:1/stream"
    with pytest.raises(ValidationError, match="sorce"):
        CameraConfig(sorce=0)
    with pytest.raises(ValidationError, match="reopen_backoff_max"):
        CameraConfig(reopen_backoff_initial=2.0, reopen_backoff_max=1.0)
    with pytest.raises(ValidationError, match="empty"):
        CameraConfig(source="  ")
    with pytest.raises(ValidationError):
        CameraConfig(backend="directshow")


def test_component_contract(twin):
    import asyncio

    from hal.component import Lifecycle

    async def body() -> None:
        d = CameraDriver(fast_config(twin.url))
        async with d:
            assert d.lifecycle == Lifecycle.ACTIVE and d.running
            assert await asyncio.to_thread(wait_until, lambda: d.latest() is not None)
            await d.deactivate()
            await d.cleanup()  # the reader stops; configure() may follow in place
            assert not d.running and d.lifecycle == Lifecycle.UNCONFIGURED
            await d.configure()
            assert d.running
            state = d.state()
            assert state.name == "camera" and state.lifecycle == Lifecycle.INACTIVE and "counters" in state.health
        assert d.lifecycle == Lifecycle.FINALIZED and not d.running

    asyncio.run(body())


def test_a_resolution_change_reaches_the_caller_unscaled(driver, twin):
    """OpenCV's FFmpeg reader scales every frame to the first one's size; the driver reads the JPEG
    packets itself, so the half-size parts of the "resized" fault arrive as 160x120 pictures."""
    assert wait_until(lambda: driver.latest() is not None)
    assert driver.latest().image.shape == (240, 320, 3)
    twin.set_fault("resized")
    assert wait_until(lambda: driver.latest().image.shape == (120, 160, 3))
    assert driver.health.counters["size_changes"] >= 1
    assert driver.snapshot()["frame_size"] == [160, 120]
    twin.set_fault("none")
    assert wait_until(lambda: driver.latest().image.shape == (240, 320, 3))


def test_frames_of_another_size_than_configured_are_refused_and_degrade(twin):
    d = CameraDriver(fast_config(twin.url, frame_width=320, frame_height=240))
    d.start()
    try:
        assert wait_until(lambda: d.health.state() == "ok")
        twin.set_fault("resized")
        assert wait_until(lambda: d.health.state() == "degraded")
        assert "160x120" in (d.health.degraded_reason() or "")
        assert d.health.counters["wrong_size"] >= 1
        assert d.latest().image.shape == (240, 320, 3)  # nothing of the wrong size was published
        twin.set_fault("none")
        assert wait_until(lambda: d.health.state() == "ok")
    finally:
        assert d.stop()
