"""Helpers for the vcan suite: is a SocketCAN interface usable, and bounded receives.

Timeouts here are upper bounds for a slow machine (a VM without KVM runs Python ~30x slower than
a host); no test measures how fast anything happens.
"""

from __future__ import annotations

import socket
import time
from collections.abc import Callable
from pathlib import Path

import can

ARPHRD_CAN = 280  # /sys/class/net/<if>/type of a CAN interface (linux/if_arp.h)
IFF_UP = 0x1
SEND_TIMEOUT = 1.0  # [s] socketcan treats a send timeout of None as 0: always pass one
RECEIVE_TIMEOUT = 10.0  # [s] upper bound for a frame that must arrive
QUIET_TIMEOUT = 0.5  # [s] how long to listen when checking that nothing (more) arrives


def vcan_problem(channel: str, sys_class_net: Path = Path("/sys/class/net")) -> str | None:
    """Why `channel` cannot carry SocketCAN traffic, or None if it can (exists, is CAN, is up)."""
    try:
        socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
    except (AttributeError, OSError) as exc:
        return f"this kernel has no SocketCAN (socket(AF_CAN): {exc})"
    device = sys_class_net / channel
    if not device.exists():
        return f"no network interface {channel}"
    kind = int((device / "type").read_text().strip())
    if kind != ARPHRD_CAN:
        return f"{channel} is not a CAN interface (type {kind}, expected {ARPHRD_CAN})"
    flags = int((device / "flags").read_text().strip(), 16)
    if not flags & IFF_UP:
        return f"{channel} is down (ip link set up {channel})"
    return None


def send(bus: can.BusABC, frame: can.Message) -> None:
    """Send one frame with an explicit timeout."""
    bus.send(frame, timeout=SEND_TIMEOUT)


def receive(bus: can.BusABC, timeout: float = RECEIVE_TIMEOUT) -> can.Message:
    """The next frame on `bus`; AssertionError if none arrives within `timeout` [s]."""
    frame = bus.recv(timeout=timeout)
    assert frame is not None, f"no frame on {bus.channel_info} within {timeout} s"
    return frame


def receive_matching(
    bus: can.BusABC, accept: Callable[[can.Message], bool], timeout: float = RECEIVE_TIMEOUT
) -> can.Message:
    """The first frame for which `accept` is true, skipping others; AssertionError after `timeout` [s]."""
    deadline = time.monotonic() + timeout
    while (left := deadline - time.monotonic()) > 0:
        frame = bus.recv(timeout=left)
        if frame is not None and accept(frame):
            return frame
    raise AssertionError(f"no matching frame on {bus.channel_info} within {timeout} s")


def drain(bus: can.BusABC, quiet: float = QUIET_TIMEOUT) -> list[can.Message]:
    """Every frame that arrives until the bus has been quiet for `quiet` [s]."""
    frames = []
    while (frame := bus.recv(timeout=quiet)) is not None:
        frames.append(frame)
    return frames
