"""Camera driver: `cv2.VideoCapture` read in a background thread that keeps only the newest frame.

The reader thread opens the configured source, reads as fast as the source delivers and keeps
the newest frame with its capture time and a sequence number; the caller (the daemon's asyncio
loop) takes it with `latest()`, which never blocks on the device. When the source drops (a read
fails, the open fails) or stalls (no new frame for `stall_timeout`, which covers a frozen stream
sending the same picture again and again), the capture is released and reopened after a wait that
doubles on every failed attempt up to `reopen_backoff_max`, and goes back to the initial wait
once frames flow again. Health (`hal.health.Health`): updated on every new frame; stale after
`stale_after` without one; fault set while the source cannot be opened; counters:
open_attempts, reopen_attempts, open_failures, read_failures, frozen_frames, stall_reopens,
frames_dropped (replaced by a newer frame before anyone took them), bad_frames, size_changes
(a frame of another size than the one before it), wrong_size (a frame of another size than
`frame_width` x `frame_height`, when configured: not published, health degraded).

Frames are delivered at the size they were sent at, never scaled. OpenCV's FFmpeg reader scales
every decoded frame to the size of the stream's first frame (checked with opencv-python-headless
4.x on the twin's HTTP MJPEG stream: 160x120 parts came out as 320x240 upscaled pictures, 640x480
ones downscaled), which would hide a camera that changed its resolution from everything after it.
So an MJPEG source opened by FFmpeg (`decode_mjpeg`) is read as its JPEG packets
(CAP_PROP_FORMAT = -1) and each packet is decoded here (`cv2.imdecode`), with its own size. Other
codecs are decoded by OpenCV (a V4L2 device does not change size while it streams).
"""

from __future__ import annotations

import asyncio
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, cast

import cv2
import numpy as np
from numpy.typing import NDArray

from hal.component import Component, ComponentState, Lifecycle
from hal.health import Health

from .config import BACKENDS, CameraConfig


@dataclass(frozen=True)
class Frame:
    """One camera frame: image (H,W,3) BGR uint8; seq: 1, 2, ... over the driver's life (new
    frames only); t_mono: time.monotonic() when the read returned [s]; t_ns: time.time_ns() then."""

    image: NDArray[np.uint8]
    seq: int
    t_mono: float
    t_ns: int


class CameraDriver(Component):
    """Background reader of one OpenCV capture source.

    The HAL component contract (hal.component): `configure()` starts the reader thread (which
    opens the source and keeps reopening it); `activate()` / `deactivate()` change nothing (frames
    flow whenever the reader runs); `cleanup()` stops the reader and releases the source
    (configure() may follow); `shutdown()` (idempotent) does so for good; `async with`. `start()`
    is the synchronous configure + activate; `stop(timeout)` the synchronous shutdown for callers
    on a thread (True when the reader ended within the timeout).
    """

    component_name = "camera"

    def __init__(self, config: CameraConfig | None = None, name: str = "camera",
                 capture_factory: Callable[[CameraConfig], Any] | None = None) -> None:
        self.config = config or CameraConfig()
        self.health = Health(name=name, stale_after=self.config.stale_after)
        self.component_name = name
        self._open_capture = capture_factory or _open_opencv_capture
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._latest: Frame | None = None
        self._taken = True
        self._seq = 0
        self._backoff = self.config.reopen_backoff_initial
        self._opened_once = False
        self._size: tuple[int, int] | None = None  # (width, height) of the last frame [px]
        self.is_open = False

    # --- lifecycle ---------------------------------------------------------------------------
    def start(self) -> None:
        """Start the reader thread (no-op if it runs): configure + activate."""
        self._require_state(Lifecycle.UNCONFIGURED, Lifecycle.INACTIVE, Lifecycle.ACTIVE, action="start()")
        self._lifecycle = Lifecycle.ACTIVE
        self._start_reader()

    def _start_reader(self) -> None:
        with self._lock:
            if self._thread is not None and self._thread.is_alive():
                return
            self._stop.clear()
            self._thread = threading.Thread(target=self._run, name=f"{self.health.name}-reader", daemon=True)
            self._thread.start()

    def stop(self, timeout: float | None = None) -> bool:
        """The synchronous shutdown: stop the reader and release the source for good; True when
        the thread ended within the timeout (default config.stop_timeout)."""
        self._lifecycle = Lifecycle.FINALIZED
        return self._stop_reader(timeout)

    async def _on_configure(self) -> None:
        self._start_reader()

    async def _on_cleanup(self) -> None:
        await asyncio.to_thread(self._stop_reader, None)

    async def _on_shutdown(self, was: Lifecycle) -> None:
        await asyncio.to_thread(self._stop_reader, None)

    def state(self) -> ComponentState:
        """Snapshot: lifecycle and `snapshot()` (health plus source, open, backoff)."""
        return ComponentState(self.component_name, Lifecycle(self._lifecycle), self.snapshot())

    def _stop_reader(self, timeout: float | None) -> bool:
        with self._lock:
            thread = self._thread
            self._thread = None
        if thread is None:
            return True
        self._stop.set()
        thread.join(self.config.stop_timeout if timeout is None else timeout)
        if thread.is_alive():
            self.health.count("stop_timeouts")
            return False
        return True

    @property
    def running(self) -> bool:
        t = self._thread
        return t is not None and t.is_alive()

    # --- caller side -------------------------------------------------------------------------
    def latest(self) -> Frame | None:
        """The newest frame (None before the first); never waits for the device."""
        with self._lock:
            self._taken = True
            return self._latest

    def snapshot(self) -> dict[str, Any]:
        """Health snapshot plus the source, whether it is open and the current reopen wait."""
        snap = self.health.snapshot()
        snap.update(source=str(self.config.source), open=self.is_open, backoff_s=round(self._backoff, 3),
                    last_seq=self._seq, frame_size=list(self._size) if self._size is not None else None)
        return snap

    # --- reader thread -----------------------------------------------------------------------
    def _publish(self, image: NDArray[np.uint8], t_mono: float) -> None:
        with self._lock:
            if self._latest is not None and not self._taken:
                self.health.count("frames_dropped")
            self._seq += 1
            self._latest = Frame(image=image, seq=self._seq, t_mono=t_mono, t_ns=time.time_ns())
            self._taken = False
        self.health.mark_update(t_mono)

    def _size_ok(self, width: int, height: int) -> bool:
        """Note a size change; refuse a frame of another size than the configured one (degraded)."""
        if self._size is not None and self._size != (width, height):
            self.health.count("size_changes")
        self._size = (width, height)
        want = (self.config.frame_width, self.config.frame_height)
        if None in want or want == (width, height):
            self.health.clear_degraded("frame_size")
            return True
        self.health.count("wrong_size")
        self.health.set_degraded("frame_size", f"frames of {width}x{height} px, configured {want[0]}x{want[1]}")
        return False

    def _wait_backoff(self) -> None:
        self._stop.wait(self._backoff)
        self._backoff = min(self._backoff * self.config.reopen_backoff_factor, self.config.reopen_backoff_max)

    def _run(self) -> None:
        cfg = self.config
        cap = None
        prev: NDArray[np.uint8] | None = None
        last_new = time.monotonic()
        try:
            while not self._stop.is_set():
                if cap is None:
                    self.health.count("reopen_attempts" if self._opened_once else "open_attempts")
                    try:
                        cap = self._open_capture(cfg)
                    except Exception as exc:  # a backend that raises must not end the thread
                        cap = None
                        reason = f"{type(exc).__name__}: {exc}"
                    else:
                        reason = "the source did not open"
                    if cap is None or not cap.isOpened():
                        if cap is not None:
                            cap.release()
                        cap = None
                        self.health.count("open_failures")
                        self.health.set_fault(f"cannot open camera source {cfg.source!r}: {reason}")
                        self._wait_backoff()
                        continue
                    self._opened_once = True
                    self.is_open = True
                    # `prev` survives the reopen: a frozen source sends the old picture again
                    last_new = time.monotonic()
                try:
                    ok, image = cap.read()
                except cv2.error:
                    ok, image = False, None
                now = time.monotonic()
                if not ok or image is None:
                    self.health.count("read_failures")
                    cap.release()
                    cap, self.is_open = None, False
                    self._wait_backoff()
                    continue
                if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
                    self.health.count("bad_frames")
                elif not self._size_ok(image.shape[1], image.shape[0]):
                    pass  # counted and reported by _size_ok; never scaled to fit
                elif cfg.detect_frozen and prev is not None and np.array_equal(image, prev):
                    self.health.count("frozen_frames")
                else:
                    frame = cast(NDArray[np.uint8], image)  # checked above: 8-bit, 3 channels
                    prev = frame
                    last_new = now
                    self._backoff = cfg.reopen_backoff_initial
                    self.health.clear_fault()
                    self._publish(frame, now)
                if now - last_new > cfg.stall_timeout:
                    self.health.count("stall_reopens")
                    cap.release()
                    cap, self.is_open = None, False
                    self._wait_backoff()
        finally:
            if cap is not None:
                cap.release()
            self.is_open = False


class JpegPackets:
    """A capture read as JPEG packets (CAP_PROP_FORMAT = -1), each decoded with its own size.

    Same read() / isOpened() / release() as cv2.VideoCapture; a packet that does not decode is a
    failed read of that frame (ok False is not returned for it: the stream is fine, the frame is
    not), given as an empty image so that the reader counts a bad frame.
    """

    def __init__(self, capture: cv2.VideoCapture) -> None:
        self.capture = capture
        self.undecodable = 0

    def isOpened(self) -> bool:  # cv2.VideoCapture's name
        return bool(self.capture.isOpened())

    def read(self) -> tuple[bool, NDArray[np.uint8] | None]:
        ok, packet = self.capture.read()
        if not ok or packet is None:
            return False, None
        image = cv2.imdecode(np.asarray(packet, dtype=np.uint8).reshape(-1), cv2.IMREAD_COLOR)
        if image is None:
            self.undecodable += 1
            return True, np.zeros((0, 0), np.uint8)
        return True, np.asarray(image, dtype=np.uint8)

    def release(self) -> None:
        self.capture.release()

    def get(self, prop: int) -> float:
        return float(self.capture.get(prop))


def _fourcc(cap: cv2.VideoCapture) -> str:
    code = int(cap.get(cv2.CAP_PROP_FOURCC))
    return "".join(chr((code >> (8 * i)) & 0xFF) for i in range(4))


def _open_opencv_capture(cfg: CameraConfig) -> cv2.VideoCapture | JpegPackets:
    """Open the configured source with OpenCV.

    The open/read timeouts are passed to the backends that take them (FFmpeg, GStreamer; OpenCV
    refuses to open with a parameter the backend does not support), so for 'any' on a path or
    URL the open is tried with them first and then without. Frame size and rate are requested
    after the open (devices take them, streams ignore them).
    """
    api = getattr(cv2, BACKENDS[cfg.backend])
    timeouts = [
        cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, int(cfg.open_timeout * 1000),
        cv2.CAP_PROP_READ_TIMEOUT_MSEC, int(cfg.read_timeout * 1000),
    ]
    if cfg.backend == "ffmpeg":
        cap = cv2.VideoCapture(cfg.source, api, [*timeouts, cv2.CAP_PROP_N_THREADS, 1])
    elif cfg.backend == "gstreamer":
        cap = cv2.VideoCapture(cfg.source, api, timeouts)
    elif cfg.backend == "any" and isinstance(cfg.source, str):
        cap = cv2.VideoCapture(cfg.source, api, timeouts)
        if not cap.isOpened():
            cap.release()
            cap = cv2.VideoCapture(cfg.source, api)
    else:
        cap = cv2.VideoCapture(cfg.source, api)
    if not cap.isOpened():
        return cap
    if cfg.decode_mjpeg and cap.getBackendName() == "FFMPEG" and _fourcc(cap) == "MJPG" \
            and cap.set(cv2.CAP_PROP_FORMAT, -1):
        return JpegPackets(cap)  # a stream: the size requests below would be ignored anyway
    for prop, value in ((cv2.CAP_PROP_FRAME_WIDTH, cfg.frame_width),
                        (cv2.CAP_PROP_FRAME_HEIGHT, cfg.frame_height), (cv2.CAP_PROP_FPS, cfg.fps)):
        if value is not None:
            cap.set(prop, float(value))
    return cap
