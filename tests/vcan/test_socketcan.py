"""python-can's `socketcan` interface on a real kernel vcan interface: frames between bus
instances and between processes, standard and extended ids, remote frames, kernel filters.

Ids follow ODrive CAN Simple where it matters: 11-bit id = node_id << 5 | cmd_id."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable

import can
import pytest

from .bus_helpers import RECEIVE_TIMEOUT, drain, receive, send

pytestmark = pytest.mark.vcan

SET_INPUT_VEL = 0x0D
GET_ENCODER_ESTIMATES = 0x09
HEARTBEAT = 0x01


def odrive_id(node_id: int, cmd_id: int) -> int:
    return node_id << 5 | cmd_id


BusFactory = Callable[..., can.BusABC]


def test_a_standard_frame_goes_from_one_bus_to_another(open_bus: BusFactory, vcan_channel: str) -> None:
    sender, receiver = open_bus(), open_bus()
    payload = bytes([0x00, 0x00, 0x80, 0x3F, 0x00, 0x00, 0x00, 0x00])  # f32 1.0, f32 0.0
    send(sender, can.Message(arbitration_id=odrive_id(1, SET_INPUT_VEL), data=payload, is_extended_id=False))
    frame = receive(receiver)
    assert frame.arbitration_id == 0x2D
    assert not frame.is_extended_id and not frame.is_remote_frame and not frame.is_error_frame
    assert frame.dlc == 8 and bytes(frame.data) == payload
    assert frame.channel == vcan_channel


def test_the_sender_hears_its_own_frame_only_when_asked(open_bus: BusFactory) -> None:
    plain, echoing, listener = open_bus(), open_bus(receive_own_messages=True), open_bus()
    send(plain, can.Message(arbitration_id=0x101, data=b"\x01", is_extended_id=False))
    send(echoing, can.Message(arbitration_id=0x102, data=b"\x02", is_extended_id=False))
    assert [f.arbitration_id for f in drain(listener)] == [0x101, 0x102]
    assert [f.arbitration_id for f in drain(plain)] == [0x102]
    assert [f.arbitration_id for f in drain(echoing)] == [0x101, 0x102]


def test_an_extended_frame_keeps_its_29_bit_id(open_bus: BusFactory) -> None:
    sender, receiver = open_bus(), open_bus()
    send(sender, can.Message(arbitration_id=0x1ABCDEF0, data=b"\xaa\xbb", is_extended_id=True))
    frame = receive(receiver)
    assert frame.is_extended_id and frame.arbitration_id == 0x1ABCDEF0 and bytes(frame.data) == b"\xaa\xbb"


def test_a_remote_frame_arrives_as_a_remote_request_with_its_length(open_bus: BusFactory) -> None:
    sender, receiver = open_bus(), open_bus()
    request = can.Message(arbitration_id=odrive_id(0, GET_ENCODER_ESTIMATES), is_remote_frame=True, dlc=8, is_extended_id=False)
    send(sender, request)
    frame = receive(receiver)
    assert frame.is_remote_frame and frame.dlc == 8 and frame.arbitration_id == 0x09


def test_a_kernel_filter_passes_only_the_matching_11_bit_id(open_bus: BusFactory) -> None:
    wanted = odrive_id(0, SET_INPUT_VEL)
    receiver = open_bus(can_filters=[{"can_id": wanted, "can_mask": 0x7FF, "extended": False}])
    sender = open_bus()
    for arbitration_id, extended in [(wanted - 1, False), (wanted, True), (odrive_id(1, SET_INPUT_VEL), False), (wanted, False)]:
        send(sender, can.Message(arbitration_id=arbitration_id, data=b"\x00" * 8, is_extended_id=extended))
    frame = receive(receiver)
    assert frame.arbitration_id == wanted and not frame.is_extended_id
    assert drain(receiver) == []


def test_a_node_mask_filter_passes_every_command_of_one_node(open_bus: BusFactory) -> None:
    receiver = open_bus(can_filters=[{"can_id": odrive_id(1, 0), "can_mask": 0x7E0, "extended": False}])
    sender = open_bus()
    for node, cmd in [(0, HEARTBEAT), (1, HEARTBEAT), (2, SET_INPUT_VEL), (1, GET_ENCODER_ESTIMATES), (1, SET_INPUT_VEL)]:
        send(sender, can.Message(arbitration_id=odrive_id(node, cmd), data=b"\x00" * 8, is_extended_id=False))
    assert [f.arbitration_id for f in drain(receiver)] == [odrive_id(1, HEARTBEAT), odrive_id(1, GET_ENCODER_ESTIMATES), odrive_id(1, SET_INPUT_VEL)]


def test_a_burst_arrives_complete_and_in_order(open_bus: BusFactory) -> None:
    sender, receiver = open_bus(), open_bus()
    for sequence in range(200):
        send(sender, can.Message(arbitration_id=0x123, data=sequence.to_bytes(2, "little"), is_extended_id=False))
    received = [int.from_bytes(frame.data, "little") for frame in drain(receiver)]
    assert received == list(range(200))


ECHO_PEER = """
import sys, can
bus = can.Bus(interface="socketcan", channel=sys.argv[1])
print("ready", flush=True)
frame = bus.recv(timeout=float(sys.argv[2]))
if frame is not None:
    bus.send(can.Message(arbitration_id=frame.arbitration_id + 1, data=bytes(frame.data)[::-1],
                         is_extended_id=False), timeout=1.0)
bus.shutdown()
sys.exit(0 if frame is not None else 3)
"""


def test_a_frame_goes_to_another_process_and_its_answer_comes_back(open_bus: BusFactory, vcan_channel: str) -> None:
    bus = open_bus()
    peer = subprocess.Popen(
        [sys.executable, "-c", ECHO_PEER, vcan_channel, str(RECEIVE_TIMEOUT * 6)],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert peer.stdout is not None
        assert peer.stdout.readline().strip() == "ready"  # the peer's socket is bound: it hears what follows
        send(bus, can.Message(arbitration_id=0x200, data=b"\x01\x02\x03", is_extended_id=False))
        answer = receive(bus, timeout=RECEIVE_TIMEOUT * 6)
        assert answer.arbitration_id == 0x201 and bytes(answer.data) == b"\x03\x02\x01"
        assert peer.wait(timeout=RECEIVE_TIMEOUT * 6) == 0
    finally:
        if peer.poll() is None:
            peer.kill()
            peer.wait()
