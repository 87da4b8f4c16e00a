"""Twin of the robot's A02YYUW ultrasonic sensors: one pty per sensor, frames ray-cast in a world.

Each sensor is a pseudo-terminal (`pty.openpty`); the driver opens the slave path (or, with
`link_dir`, a stable symlink to it, like a udev /dev/serial/by-id link) exactly as it would open
a USB serial adapter. Every emission writes one frame per sensor: the nearest hit of several rays
spread over the beam cone (mount poses and cones of the robot description's `UltrasonicMount`s),
plus uniform noise of +-noise metres, rounded to millimetres. Nothing hit within the sensor's
physical range gives `no_echo_mm` (a value beyond any configured max_range).

Faults (`UltrasonicFaults`, per sensor, switchable at run time): garbage bytes, bad checksums,
frames split across writes, a stream that starts mid-frame, a sensor that stops, a sensor stuck
at a value, and unplugging / replugging the device (`unplug`, `replug`).

The world is anything with `raycast(origins (N,2), angles (N,), max_range) -> (N,)` ranges [m]
(inf = no hit) and `robot_pose -> (3,)` x, y, yaw in the world frame.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import os
import pty
import tty
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Protocol

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field

from hal.ultrasonic.frame import FRAME_LENGTH, MAX_DISTANCE_MM, encode_frame
from robotd.description import UltrasonicMount

FloatArray = NDArray[np.float64]


class RaycastWorld(Protocol):
    """What the twin needs from the world simulator."""

    def raycast(self, origins: FloatArray, angles: FloatArray, max_range: float) -> FloatArray: ...

    @property
    def robot_pose(self) -> FloatArray: ...


class UltrasonicFaults(BaseModel):
    """Fault injection for one sensor; assign fields at run time (validated on assignment).

    Rates are probabilities per emitted frame.
    """

    model_config = ConfigDict(extra="forbid", validate_assignment=True)

    garbage_rate: float = Field(0.0, ge=0, le=1, description="chance of a burst of random bytes before a frame")
    garbage_length: int = Field(7, ge=1, le=4096, description="bytes per garbage burst")
    bad_checksum_rate: float = Field(0.0, ge=0, le=1, description="chance that a frame's SUM byte is wrong")
    split_rate: float = Field(0.0, ge=0, le=1, description="chance that a frame is split over two writes")
    start_mid_frame: bool = Field(False, description="one-shot: the next frame loses its first bytes")
    stopped: bool = Field(False, description="the sensor sends nothing")
    stuck_mm: int | None = Field(None, ge=0, le=MAX_DISTANCE_MM, description="the sensor repeats this value [mm]")


class _Line:
    """One pty: master written by the twin, slave opened by the driver."""

    def __init__(self, link: Path | None) -> None:
        self.master, self.slave = pty.openpty()
        tty.setraw(self.slave)  # no echo, no line discipline before the driver configures it
        os.set_blocking(self.master, False)
        self.slave_path = os.ttyname(self.slave)
        self.link = link
        if link is not None:
            if link.is_symlink() or link.exists():
                link.unlink()
            link.symlink_to(self.slave_path)

    @property
    def path(self) -> str:
        return str(self.link) if self.link is not None else self.slave_path

    def close(self) -> None:
        for fd in (self.master, self.slave):
            with contextlib.suppress(OSError):
                os.close(fd)
        if self.link is not None and self.link.is_symlink():
            self.link.unlink()


class UltrasonicTwin:
    """The four (or any number of) sensors of the robot as ptys streaming A02YYUW frames.

    world: the simulated world (see RaycastWorld). sensors: the sensors' mounts and cones (a driver's
    sensor configs do: their ports are ignored; the twin's are in `ports`). rate_hz: frames per second per sensor when `run()` drives
    it. noise: half-width of the uniform range noise [m]. rays_per_beam: rays over the cone.
    physical_max_range: farthest echo the sensor reports [m]. link_dir: if given, each sensor is
    also reachable as the symlink link_dir/<name>, which survives unplug/replug. open_ptys: False
    for an in-process twin that only produces bytes (`frames()`), e.g. in a benchmark.
    """

    def __init__(
        self,
        world: RaycastWorld,
        sensors: Sequence[UltrasonicMount],
        *,
        rate_hz: float = 10.0,
        noise: float = 0.01,
        rays_per_beam: int = 7,
        physical_max_range: float = 4.5,
        link_dir: str | os.PathLike[str] | None = None,
        seed: int | None = 0,
        open_ptys: bool = True,
    ) -> None:
        if rate_hz <= 0 or rays_per_beam < 1 or noise < 0 or physical_max_range <= 0:
            raise ValueError("rate_hz and physical_max_range must be > 0, rays_per_beam >= 1, noise >= 0")
        self.world = world
        self.sensors = list(sensors)
        self.names = [s.name for s in self.sensors]
        self.rate_hz = rate_hz
        self.noise = noise
        self.physical_max_range = physical_max_range
        self.no_echo_mm = round(physical_max_range * 1000.0)
        self.faults: dict[str, UltrasonicFaults] = {n: UltrasonicFaults() for n in self.names}
        self.counters: Counter[str] = Counter()
        self._rng = np.random.default_rng(seed)
        self._mounts = np.array([[s.mount.x, s.mount.y, s.mount.yaw] for s in self.sensors], dtype=float)
        half = np.array([s.cone_half_angle for s in self.sensors])
        spread = np.linspace(-1.0, 1.0, rays_per_beam) if rays_per_beam > 1 else np.zeros(1)
        self._ray_offsets = half[:, None] * spread[None, :]  # (S, R) [rad] from each beam axis
        self._carry: dict[str, bytes] = {n: b"" for n in self.names}
        self._link_dir = Path(link_dir) if link_dir is not None else None
        if self._link_dir is not None:
            self._link_dir.mkdir(parents=True, exist_ok=True)
        self._lines: dict[str, _Line | None] = {}
        if open_ptys:
            for n in self.names:
                self._lines[n] = self._new_line(n)
        self._task: asyncio.Task[None] | None = None

    # ---------------------------------------------------------------- ports
    def _new_line(self, name: str) -> _Line:
        return _Line(self._link_dir / name if self._link_dir is not None else None)

    @property
    def ports(self) -> dict[str, str]:
        """Sensor name -> path the driver opens (the symlink with link_dir, else the pty slave)."""
        return {n: line.path for n, line in self._lines.items() if line is not None}

    def unplug(self, name: str) -> None:
        """Close the sensor's pty, as if its USB adapter was pulled: the driver's reads fail."""
        line = self._lines.get(name)
        if line is not None:
            line.close()
        self._lines[name] = None
        self._carry[name] = b""

    def replug(self, name: str) -> str:
        """A fresh pty for the sensor (same symlink path with link_dir); returns its path."""
        if name not in self.names:
            raise KeyError(name)
        self.unplug(name)
        line = self._new_line(name)
        self._lines[name] = line
        return line.path

    # ---------------------------------------------------------------- measurement
    def sensor_poses(self) -> FloatArray:
        """(S, 3) x, y, yaw of every sensor in the world frame, from the robot pose."""
        x, y, yaw = (float(v) for v in np.asarray(self.world.robot_pose, dtype=float)[:3])
        c, s = math.cos(yaw), math.sin(yaw)
        mx, my, myaw = self._mounts.T
        return np.stack([x + c * mx - s * my, y + s * mx + c * my, yaw + myaw], axis=1)

    def true_ranges(self) -> FloatArray:
        """(S,) nearest hit over each beam cone [m], inf if nothing within physical_max_range."""
        poses = self.sensor_poses()
        s, r = self._ray_offsets.shape
        origins = np.repeat(poses[:, :2], r, axis=0)
        angles = (poses[:, 2:3] + self._ray_offsets).reshape(-1)
        hits = np.asarray(self.world.raycast(origins, angles, self.physical_max_range), dtype=float)
        hits = np.where(np.isfinite(hits) & (hits <= self.physical_max_range), hits, np.inf)
        return hits.reshape(s, r).min(axis=1)

    def measure_mm(self) -> list[int]:
        """One noisy measurement per sensor [mm], as the sensor would put it in a frame."""
        ranges = self.true_ranges()
        noisy = ranges + self._rng.uniform(-self.noise, self.noise, size=ranges.shape)
        out = []
        for value in noisy:
            if not math.isfinite(value):
                out.append(self.no_echo_mm)
            else:
                out.append(int(min(max(round(value * 1000.0), 0), self.no_echo_mm)))
        return out

    # ---------------------------------------------------------------- bytes
    def frames(self) -> dict[str, bytes]:
        """The bytes every sensor sends in this emission, faults applied (advances fault state)."""
        measured = self.measure_mm()
        out: dict[str, bytes] = {}
        for name, mm in zip(self.names, measured, strict=True):
            f = self.faults[name]
            if f.stopped:
                self._carry[name] = b""
                out[name] = b""
                continue
            frame = bytearray(encode_frame(f.stuck_mm if f.stuck_mm is not None else mm))
            if f.bad_checksum_rate and self._rng.random() < f.bad_checksum_rate:
                frame[3] ^= int(self._rng.integers(1, 256))
                self.counters["bad_checksum"] += 1
            chunk = bytearray(self._carry[name])
            self._carry[name] = b""
            if f.garbage_rate and self._rng.random() < f.garbage_rate:
                chunk += self._rng.integers(0, 256, size=f.garbage_length, dtype=np.uint8).tobytes()
                self.counters["garbage_bursts"] += 1
            if f.start_mid_frame:
                f.start_mid_frame = False
                frame = frame[int(self._rng.integers(1, FRAME_LENGTH)) :]
                self.counters["mid_frame_starts"] += 1
            elif f.split_rate and self._rng.random() < f.split_rate:
                cut = int(self._rng.integers(1, FRAME_LENGTH))
                self._carry[name] = bytes(frame[cut:])
                frame = frame[:cut]
                self.counters["split_frames"] += 1
            chunk += frame
            out[name] = bytes(chunk)
        return out

    def emit(self) -> dict[str, bytes]:
        """Write one emission to the ptys (non-blocking; what does not fit is dropped and counted)."""
        out = self.frames()
        for name, data in out.items():
            line = self._lines.get(name)
            if line is None or not data:
                continue
            try:
                written = os.write(line.master, data)
            except BlockingIOError:
                written = 0
            except OSError:
                self.counters["write_errors"] += 1
                continue
            if written < len(data):
                self.counters["dropped_bytes"] += len(data) - written
        return out

    # ---------------------------------------------------------------- asyncio
    async def run(self) -> None:
        """Emit at rate_hz on absolute deadlines until cancelled."""
        loop = asyncio.get_running_loop()
        period = 1.0 / self.rate_hz
        deadline = loop.time()
        while True:
            self.emit()
            deadline += period
            delay = deadline - loop.time()
            if delay < 0:  # fell behind (suspended loop): skip the missed emissions
                self.counters["overruns"] += 1
                deadline = loop.time()
                delay = 0.0
            await asyncio.sleep(delay)

    def start(self) -> asyncio.Task[None]:
        """Run `run()` as a task on the running loop (once)."""
        if self._task is None or self._task.done():
            self._task = asyncio.get_running_loop().create_task(self.run(), name="ultrasonic-twin")
        return self._task

    async def stop(self) -> None:
        """Cancel the emitting task, if any."""
        task, self._task = self._task, None
        if task is not None:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task

    def close(self) -> None:
        """Close every pty (the driver sees the devices vanish). Idempotent."""
        if self._task is not None:
            self._task.cancel()
            self._task = None
        for name in list(self._lines):
            self.unplug(name)
        self._lines.clear()
