"""The camera twin: render the world from the robot's camera at a fixed rate, serve it as MJPEG.

    twin = CameraTwin(world)              # anything with outlines(), obstacle_height(i), robot_pose
    twin.start(); print(twin.url)         # http://127.0.0.1:<port>/stream, for cv2.VideoCapture
    twin.set_fault("frozen")              # "none" | "frozen" | "lost" | "stalled" | "resized", at run time
    twin.stop()

The scene can also be a callable returning a `SceneView` (tests use simple scenes that way).
Rendering runs in its own thread on an absolute schedule (`fps`), counting overruns; the world
is read under `lock` when one is given (the simulator steps the world in another thread).
"""

from __future__ import annotations

import math
import threading
import time
from collections import Counter
from collections.abc import Callable
from contextlib import nullcontext
from typing import Any, Protocol, runtime_checkable

import cv2
import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field

from robotd.description import CameraModelParams

from ..truth import CameraTruth, TruthOverride
from .lens import TwinCamera
from .mjpeg import MjpegServer, StreamFault
from .renderer import CameraRenderer, RenderParams, SceneView


class CameraTwinParams(BaseModel):
    """The twin's camera, picture, rate and where it serves."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    camera: CameraModelParams = Field(default_factory=CameraModelParams, description="the described camera")
    truth: TruthOverride = Field(default_factory=TruthOverride, description="how the simulated camera differs from it")
    render: RenderParams = RenderParams()
    fps: float = Field(12.0, gt=0, le=60, description="frames rendered and served per second")
    jpeg_quality: int = Field(85, ge=10, le=100)
    host: str = Field("127.0.0.1", description="address the stream binds to")
    port: int = Field(0, ge=0, le=65535, description="0: the OS picks a free port (see CameraTwin.port)")
    path: str = Field("/stream", pattern=r"^/[A-Za-z0-9_./-]*$")
    seed: int = Field(0, ge=0, description="seed of the floor texture and the sensor noise")


@runtime_checkable
class CameraScene(Protocol):
    """What the twin needs from the world (firmware_sim.world.World provides it)."""

    def outlines(self) -> list[Any]: ...

    def obstacle_height(self, i: int) -> float: ...

    @property
    def robot_pose(self) -> Any: ...


def _bounds_of(scene: Any) -> tuple[float, float, float, float] | None:
    b = getattr(scene, "bounds", None)
    if callable(b):
        b = b()
    if b is not None:
        arr = np.asarray(b, dtype=np.float64).reshape(-1)
        if arr.size == 4:
            return (float(arr[0]), float(arr[1]), float(arr[2]), float(arr[3]))
    w, h = getattr(scene, "width", None), getattr(scene, "height", None)
    if w is not None and h is not None:
        return (0.0, 0.0, float(w), float(h))
    return None


def view_of(scene: CameraScene) -> SceneView:
    """Snapshot of a world-like scene: outlines, heights, robot pose and border walls."""
    outlines = [np.asarray(o, dtype=np.float64) for o in scene.outlines()]
    heights = [float(scene.obstacle_height(i)) for i in range(len(outlines))]
    return SceneView(outlines, heights, np.asarray(scene.robot_pose, dtype=np.float64)[:3].copy(), _bounds_of(scene))


class CameraTwin:
    """Renders `scene` with the simulated camera and publishes JPEGs on an MJPEG server.

    camera: the simulated camera (e.g. a World's `robot.camera`); default: params.camera changed
    by params.truth.
    """

    def __init__(self, scene: CameraScene | Callable[[], SceneView], params: CameraTwinParams | None = None,
                 lock: threading.Lock | threading.RLock | None = None, camera: CameraTruth | None = None) -> None:
        self.params = params or CameraTwinParams()
        truth = camera or CameraTruth.from_description(self.params.camera, self.params.truth)
        self.camera = TwinCamera(truth)
        self.renderer = CameraRenderer(self.camera, self.params.render, seed=self.params.seed)
        self.server = MjpegServer(self.params.host, self.params.port, self.params.path)
        if isinstance(scene, CameraScene):
            world = scene
            self._snapshot: Callable[[], SceneView] = lambda: view_of(world)
        elif callable(scene):
            self._snapshot = scene
        else:
            raise TypeError("scene must be world-like (outlines, obstacle_height, robot_pose) or a callable -> SceneView")
        self._lock = lock
        self.counters: Counter[str] = Counter()
        self.last_render_ms = math.nan
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # --- lifecycle ---------------------------------------------------------------------------
    def start(self) -> None:
        """Serve, render one frame at once, then keep rendering at `fps` (idempotent)."""
        if self._thread is not None and self._thread.is_alive():
            return
        self.server.start()
        self.render_once()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="camera-twin", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        """Stop rendering and serving (idempotent)."""
        thread, self._thread = self._thread, None
        self._stop.set()
        if thread is not None:
            thread.join(timeout)
        self.server.stop()

    @property
    def port(self) -> int:
        return self.server.port

    @property
    def url(self) -> str:
        return self.server.url

    def set_fault(self, fault: StreamFault | str) -> None:
        """Switch the stream fault at run time: "none", "frozen", "lost", "stalled" or "resized"
        (frames at half the camera model's size, which perception rejects)."""
        self.server.set_fault(fault)

    @property
    def fault(self) -> StreamFault:
        return self.server.fault

    # --- rendering ---------------------------------------------------------------------------
    def render_once(self) -> NDArray[np.uint8]:
        """Render the scene now, publish the JPEG, return the BGR image."""
        t0 = time.perf_counter()
        try:
            with self._lock if self._lock is not None else nullcontext():
                view = self._snapshot()
            image = self.renderer.render(view)
            if self.server.fault is StreamFault.RESIZED:
                half = cv2.resize(image, (self.camera.width // 2, self.camera.height // 2))
                image = np.asarray(half, dtype=np.uint8)
        except Exception as exc:  # a broken scene must not end the twin
            self.counters["render_errors"] += 1
            self.counters[f"render_error:{type(exc).__name__}"] += 1
            return np.zeros((self.camera.height, self.camera.width, 3), np.uint8)
        ok, jpeg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, self.params.jpeg_quality])
        if ok:
            self.server.publish(jpeg.tobytes())
            self.counters["frames"] += 1
        else:
            self.counters["encode_errors"] += 1
        self.last_render_ms = (time.perf_counter() - t0) * 1e3
        return image

    def _run(self) -> None:
        period = 1.0 / self.params.fps
        t_next = time.monotonic() + period
        while not self._stop.is_set():
            delay = t_next - time.monotonic()
            if delay > 0 and self._stop.wait(delay):
                break
            self.render_once()
            t_next += period
            now = time.monotonic()
            if now > t_next:  # overran: skip the missed slots rather than bursting
                self.counters["overruns"] += 1
                t_next = now + period - ((now - t_next) % period)
