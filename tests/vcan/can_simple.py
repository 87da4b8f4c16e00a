"""Reading recorded ODrive CAN Simple traffic, for checks from the bus's side.

Decoded here by hand from the protocol facts (docs: /work/shared/DESIGN.md, "Hardware
protocols"), not with hal.motors.odrive_protocol, so that a bug in the project's codec cannot
hide itself from these checks: 11-bit id = node_id << 5 | cmd_id, little-endian payloads.

`BusTap` records every frame on the interface, in the test process, into memory and into a
candump-format file through python-can's `can.Logger`; times are the kernel's receive stamps
(CLOCK_REALTIME, seconds), so they compare with zenoh messages' ``stamp_ns`` and do not depend on
how fast the test process runs.
"""

from __future__ import annotations

import math
import socket
import struct
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import can

HEARTBEAT = 0x01
ESTOP = 0x02
SET_AXIS_STATE = 0x07
ENCODER_ESTIMATES = 0x09
SET_CONTROLLER_MODE = 0x0B
SET_INPUT_VEL = 0x0D
SET_LIMITS = 0x0F
CLEAR_ERRORS = 0x18

AXIS_IDLE = 1
AXIS_CLOSED_LOOP = 8
ERROR_WATCHDOG_TIMER_EXPIRED = 0x800  # firmware 0.5.x
ERROR_ESTOP_REQUESTED = 0x4000  # firmware 0.5.x


@dataclass(frozen=True)
class Frame:
    """One standard-id CAN Simple frame: t [s, CLOCK_REALTIME], node id, command id, payload."""

    t: float
    node: int
    cmd: int
    data: bytes
    remote: bool = False

    def heartbeat(self) -> tuple[int, int]:
        """(axis_error, axis_state) of a Heartbeat."""
        assert self.cmd == HEARTBEAT and len(self.data) >= 5, self
        error, state = struct.unpack_from("<IB", self.data)
        return error, state

    def input_vel(self) -> float:
        """vel [turns/s] of a Set_Input_Vel."""
        assert self.cmd == SET_INPUT_VEL and len(self.data) == 8, self
        return struct.unpack("<ff", self.data)[0]

    def encoder(self) -> tuple[float, float]:
        """(pos [turns], vel [turns/s]) of an encoder estimate."""
        assert self.cmd == ENCODER_ESTIMATES and len(self.data) == 8, self
        pos, vel = struct.unpack("<ff", self.data)
        return pos, vel

    def axis_state_request(self) -> int:
        assert self.cmd == SET_AXIS_STATE and len(self.data) == 4, self
        return struct.unpack("<I", self.data)[0]


def frame_of(message: can.Message) -> Frame | None:
    """The CAN Simple view of a python-can message; None for 29-bit ids and error frames."""
    if message.is_extended_id or message.is_error_frame:
        return None
    return Frame(
        t=message.timestamp,
        node=message.arbitration_id >> 5,
        cmd=message.arbitration_id & 0x1F,
        data=bytes(message.data),
        remote=message.is_remote_frame,
    )


def read_candump(path: Path) -> list[Frame]:
    """Every standard-id frame of a candump-format .log file (python-can's LogReader)."""
    frames = []
    with can.LogReader(str(path)) as reader:
        for message in reader:
            frame = frame_of(message)
            if frame is not None:
                frames.append(frame)
    return frames


def select(frames: Iterable[Frame], *, node: int | None = None, cmd: int | None = None,
           after: float = -math.inf, before: float = math.inf) -> list[Frame]:
    """The frames of one node and/or command, with after <= t < before."""
    return [
        f for f in frames
        if (node is None or f.node == node) and (cmd is None or f.cmd == cmd) and after <= f.t < before
    ]


def rate_hz(frames: list[Frame]) -> float:
    """Mean frame rate between the first and the last frame [Hz]."""
    assert len(frames) >= 2, f"need two frames for a rate, got {len(frames)}"
    return (len(frames) - 1) / (frames[-1].t - frames[0].t)


#: the tap's socket receive buffer [bytes]: the test process is the bench's lowest priority (it
#: stands for another computer), and a socket's default ~200 kB (a few hundred frames) overflowed
#: under the noise scenario's flood while the test process waited for CPU (r6 in docs/hil.md: 56
#: of 1633 malformed frames never reached the tap)
TAP_RECEIVE_BUFFER = 16 << 20
_SO_RCVBUFFORCE = getattr(socket, "SO_RCVBUFFORCE", 33)  # root may exceed net.core.rmem_max


def _enlarge_receive_buffer(bus: can.BusABC) -> int:
    """Set the bus socket's receive buffer to TAP_RECEIVE_BUFFER (forced where allowed); the size the
    kernel reports afterwards [bytes]."""
    sock = getattr(bus, "socket", None)
    if not isinstance(sock, socket.socket):
        return 0
    try:
        sock.setsockopt(socket.SOL_SOCKET, _SO_RCVBUFFORCE, TAP_RECEIVE_BUFFER)
    except OSError:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, TAP_RECEIVE_BUFFER)
    return int(sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF))


class BusTap:
    """Every frame on the interface, into memory and a candump .log file (python-can's Logger)."""

    def __init__(self, channel: str, path: Path) -> None:
        self.path = path
        self._frames: list[Frame] = []
        self._cond = threading.Condition()
        self._bus = can.Bus(interface="socketcan", channel=channel)
        self.receive_buffer = _enlarge_receive_buffer(self._bus)
        self._logger = can.Logger(str(path))
        self._notifier = can.Notifier(self._bus, [self._logger, self._keep])

    def _keep(self, message: can.Message) -> None:
        frame = frame_of(message)
        if frame is not None:
            with self._cond:
                self._frames.append(frame)
                self._cond.notify_all()

    def frames(self, after: float = -math.inf) -> list[Frame]:
        with self._cond:
            return [f for f in self._frames if f.t >= after]

    def wait_for(self, accept: Callable[[Frame], bool], timeout: float, after: float = -math.inf) -> Frame:
        """The first frame at or after time `after` [s] that `accept`s; AssertionError after `timeout` [s]."""
        deadline = time.monotonic() + timeout
        index = 0
        with self._cond:
            while True:
                while index < len(self._frames):
                    frame = self._frames[index]
                    index += 1
                    if frame.t >= after and accept(frame):
                        return frame
                left = deadline - time.monotonic()
                if left <= 0:
                    raise AssertionError(f"no matching frame on the bus within {timeout} s")
                self._cond.wait(left)

    def close(self) -> None:
        self._notifier.stop()
        self._logger.stop()
        self._bus.shutdown()
