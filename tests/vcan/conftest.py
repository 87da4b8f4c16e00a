"""Fixtures for the vcan suite: a checked SocketCAN interface and python-can `socketcan` buses on it.

Every test here needs a real vcan interface. Where it is missing the tests fail with the reason,
they never skip: scripts/vcan-test provides the interface (natively or inside a VM). The interface
name comes from $VCAN_CHANNEL (default vcan0).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import can
import pytest

from .bus_helpers import vcan_problem

CHANNEL = os.environ.get("VCAN_CHANNEL", "vcan0")
REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def vcan_channel() -> str:
    """The name of a SocketCAN interface that is up and of type CAN; fails the test otherwise."""
    problem = vcan_problem(CHANNEL)
    if problem is not None:
        pytest.fail(f"{problem}; the vcan suite needs real SocketCAN: run scripts/vcan-test", pytrace=False)
    return CHANNEL


@pytest.fixture(autouse=True)
def _require_vcan(vcan_channel: str) -> None:
    """Every test in this folder fails loudly, with the reason, when the interface is missing."""


@pytest.fixture
def open_bus(vcan_channel: str) -> Iterator[Callable[..., can.BusABC]]:
    """A factory of python-can `socketcan` buses on the vcan interface, all shut down afterwards.

    Keyword arguments go to `can.Bus` (e.g. `can_filters=[...]`, `receive_own_messages=True`).
    """
    opened: list[can.BusABC] = []

    def factory(**kwargs: Any) -> can.BusABC:
        bus = can.Bus(interface="socketcan", channel=vcan_channel, **kwargs)
        opened.append(bus)
        return bus

    yield factory
    for bus in opened:
        bus.shutdown()


@pytest.fixture
def vcan_bus(open_bus: Callable[..., can.BusABC]) -> can.BusABC:
    """One `socketcan` bus on the vcan interface."""
    return open_bus()


@pytest.fixture(scope="session")
def hil_out() -> Path:
    """Where results meant for the host go: $VCAN_OUT (scripts/vcan-test sets it; inside the VM
    the one directory written back to the host), else out/vcan of the repository."""
    out = Path(os.environ.get("VCAN_OUT") or REPO / "out" / "vcan")
    out.mkdir(parents=True, exist_ok=True)
    return out


@pytest.fixture(scope="session")
def hil_where() -> str:
    """"vm" or "native" ($VCAN_WHERE, set by scripts/vcan-test), for labelling measured figures."""
    return os.environ.get("VCAN_WHERE", "native")
