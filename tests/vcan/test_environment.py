"""What the hardware-in-the-loop suite relies on where it runs (natively or in the VM): a usable
vcan interface, ptys for the sensor twins, TCP on 127.0.0.1 for zenoh, a writable tmp_path."""

from __future__ import annotations

import os
import pty
import socket
import threading
from pathlib import Path

import pytest
import serial

from .bus_helpers import vcan_problem

pytestmark = pytest.mark.vcan


def test_the_vcan_interface_is_usable(vcan_channel: str) -> None:
    assert vcan_problem(vcan_channel) is None


def test_the_check_names_what_is_wrong_with_other_interfaces() -> None:
    assert vcan_problem("vcan-none") == "no network interface vcan-none"
    problem = vcan_problem("lo")
    assert problem is not None and problem.startswith("lo is not a CAN interface (type 772")


def test_a_pty_carries_serial_bytes_both_ways() -> None:
    master, slave = pty.openpty()
    try:
        with serial.Serial(os.ttyname(slave), 9600, timeout=5.0) as port:
            os.write(master, b"\xff\x01\x02\x02")
            assert port.read(4) == b"\xff\x01\x02\x02"
            port.write(b"ok")
            port.flush()
            assert os.read(master, 2) == b"ok"
    finally:
        os.close(master)
        os.close(slave)


def test_tcp_on_loopback_127_0_0_1() -> None:
    with socket.create_server(("127.0.0.1", 0)) as server:
        port = server.getsockname()[1]

        def echo_once() -> None:
            connection, _ = server.accept()
            with connection:
                connection.sendall(connection.recv(64)[::-1])

        thread = threading.Thread(target=echo_once, daemon=True)
        thread.start()
        with socket.create_connection(("127.0.0.1", port), timeout=10.0) as client:
            client.settimeout(10.0)
            client.sendall(b"robotd")
            assert client.recv(64) == b"dtobor"
        thread.join(timeout=10.0)


def test_tmp_path_is_writable(tmp_path: Path) -> None:
    (tmp_path / "candump.log").write_text("(0.0) vcan0 00D#00\n")
    assert (tmp_path / "candump.log").read_text().startswith("(0.0) vcan0")
