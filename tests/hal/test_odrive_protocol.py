"""Byte-exact CAN Simple exchanges: every message robotd uses, encoded and decoded against
hand-written frames, and every kind of bad frame."""

from __future__ import annotations

import math

import can
import pytest

from hal.motors.odrive_protocol import (
    AxisError,
    AxisState,
    BusVoltageCurrent,
    ClearErrors,
    Cmd,
    ControlMode,
    EncoderEstimates,
    Estop,
    GetRequest,
    Heartbeat,
    InputMode,
    MalformedFrame,
    SetAxisState,
    SetControllerMode,
    SetInputVel,
    SetLimits,
    arbitration_id,
    axis_error_names,
    axis_state_name,
    decode,
    encode,
    split_arbitration_id,
)


def frame(can_id: int, hex_bytes: str = "", *, remote: bool = False, dlc: int | None = None) -> can.Message:
    data = bytes.fromhex(hex_bytes)
    return can.Message(
        arbitration_id=can_id,
        is_extended_id=False,
        is_remote_frame=remote,
        data=None if remote else data,
        dlc=len(data) if dlc is None else dlc,
    )


# (node, message, id, payload) written out by hand from the 0.5.x layout: little-endian,
# float32 1.5 = 0x3FC00000, -2.0 = 0xC0000000, 2.5 = 0x40200000, 4.0 = 0x40800000,
# 10.0 = 0x41200000, 24.0 = 0x41C00000, 0.5 = 0x3F000000.
EXCHANGES = [
    (0, Heartbeat(0x800, 1), 0x001, "00 08 00 00 01 00 00 00"),
    (1, Heartbeat(0x4000, 8, 1, 0, 0x80), 0x021, "00 40 00 00 08 01 00 80"),
    (1, Estop(), 0x022, ""),
    (0, SetAxisState(AxisState.CLOSED_LOOP_CONTROL), 0x007, "08 00 00 00"),
    (1, SetAxisState(AxisState.IDLE), 0x027, "01 00 00 00"),
    (0, EncoderEstimates(1.5, -2.0), 0x009, "00 00 c0 3f 00 00 00 c0"),
    (0, SetControllerMode(ControlMode.VELOCITY_CONTROL, InputMode.PASSTHROUGH), 0x00B, "02 00 00 00 01 00 00 00"),
    (1, SetControllerMode(ControlMode.VELOCITY_CONTROL, InputMode.VEL_RAMP), 0x02B, "02 00 00 00 02 00 00 00"),
    (1, SetInputVel(2.5, 0.0), 0x02D, "00 00 20 40 00 00 00 00"),
    (0, SetInputVel(-2.0, 0.5), 0x00D, "00 00 00 c0 00 00 00 3f"),
    (0, SetLimits(4.0, 10.0), 0x00F, "00 00 80 40 00 00 20 41"),
    (1, BusVoltageCurrent(24.0, 0.5), 0x037, "00 00 c0 41 00 00 00 3f"),
    (0, ClearErrors(), 0x018, ""),
    (1, ClearErrors(), 0x038, ""),
    (63, SetInputVel(1.5, 0.0), 0x7ED, "00 00 c0 3f 00 00 00 00"),
]


@pytest.mark.parametrize(("node", "message", "can_id", "payload"), EXCHANGES)
def test_encode_is_byte_exact(node: int, message: object, can_id: int, payload: str) -> None:
    out = encode(node, message)  # type: ignore[arg-type]
    assert out.arbitration_id == can_id
    assert not out.is_extended_id and not out.is_remote_frame
    assert bytes(out.data) == bytes.fromhex(payload)
    assert out.dlc == len(bytes.fromhex(payload))


@pytest.mark.parametrize(("node", "message", "can_id", "payload"), EXCHANGES)
def test_decode_hand_written_frames(node: int, message: object, can_id: int, payload: str) -> None:
    decoded = decode(frame(can_id, payload))
    assert decoded.node_id == node
    assert decoded.message == message


def test_senders_say_the_direction() -> None:
    assert {type(m).SENDER for _, m, _, _ in EXCHANGES if isinstance(m, Heartbeat | EncoderEstimates | BusVoltageCurrent)} == {"device"}
    assert {type(m).SENDER for _, m, _, _ in EXCHANGES if isinstance(m, SetInputVel | SetLimits | Estop)} == {"host"}


def test_get_requests_are_remote_frames_with_the_answer_length() -> None:
    out = encode(1, GetRequest(Cmd.GET_ENCODER_ESTIMATES))
    assert (out.arbitration_id, out.is_remote_frame, out.dlc, bytes(out.data)) == (0x029, True, 8, b"")
    out = encode(0, GetRequest(Cmd.GET_BUS_VOLTAGE_CURRENT))
    assert (out.arbitration_id, out.is_remote_frame, out.dlc) == (0x017, True, 8)
    empty = encode(0, GetRequest(Cmd.GET_ENCODER_ESTIMATES, remote=False))
    assert (empty.arbitration_id, empty.is_remote_frame, empty.dlc) == (0x009, False, 0)


def test_decode_requests_remote_or_empty() -> None:
    assert decode(frame(0x029, remote=True, dlc=8)).message == GetRequest(Cmd.GET_ENCODER_ESTIMATES)
    assert decode(frame(0x017, remote=True, dlc=0)).message == GetRequest(Cmd.GET_BUS_VOLTAGE_CURRENT)
    assert decode(frame(0x009)).message == GetRequest(Cmd.GET_ENCODER_ESTIMATES, remote=False)
    with pytest.raises(ValueError, match="cannot be requested"):
        GetRequest(Cmd.SET_INPUT_VEL)


def test_ids_pack_node_and_command() -> None:
    assert arbitration_id(0, Cmd.HEARTBEAT) == 0x001
    assert arbitration_id(5, Cmd.SET_LIMITS) == (5 << 5) | 0x0F == 0x0AF
    assert split_arbitration_id(0x7ED) == (63, 0x0D)
    for bad_node, bad_cmd in ((64, 1), (-1, 1), (0, 32)):
        with pytest.raises(ValueError):
            arbitration_id(bad_node, bad_cmd)


@pytest.mark.parametrize(
    ("bad", "kind", "node"),
    [
        (frame(0x001, "00 00 00 00 01 00 00"), "wrong_length", 0),  # heartbeat, 7 bytes
        (frame(0x001, "00 00 00 00 01 00 00 00 00", dlc=8), "wrong_length", 0),  # DLC and data disagree
        (frame(0x029, "00 00 c0 3f"), "wrong_length", 1),  # encoder estimates, 4 bytes
        (frame(0x007, "08 00 00 00 00 00 00 00"), "wrong_length", 0),  # Set_Axis_State padded to 8
        (frame(0x00D, "00 00 20 40"), "wrong_length", 0),
        (frame(0x022, "00"), "wrong_length", 1),  # Estop with a payload
        (frame(0x018, "00 00"), "wrong_length", 0),  # Clear_Errors with 2 bytes
        (frame(0x009, "00 00 c0 7f 00 00 00 00"), "non_finite", 0),  # NaN position
        (frame(0x029, "00 00 00 00 00 00 80 7f"), "non_finite", 1),  # +inf velocity
        (frame(0x00D, "00 00 80 ff 00 00 00 00"), "non_finite", 0),  # -inf input velocity
        (frame(0x02F, "00 00 c0 7f 00 00 20 41"), "non_finite", 1),  # NaN limit
        (frame(0x037, "00 00 c0 41 00 00 c0 ff"), "non_finite", 1),  # NaN current
        (frame(0x01F, "00"), "unknown_command", 0),
        (frame(0x03E, ""), "unknown_command", 1),  # 0x1E not used by robotd
        (frame(0x021, remote=True, dlc=8), "unexpected_remote", 1),  # heartbeat cannot be requested
    ],
)
def test_malformed_frames_raise_with_kind(bad: can.Message, kind: str, node: int) -> None:
    with pytest.raises(MalformedFrame) as info:
        decode(bad)
    assert info.value.kind == kind
    assert info.value.node_id == node


def test_extended_ids_and_error_frames_are_not_can_simple() -> None:
    with pytest.raises(MalformedFrame) as info:
        decode(can.Message(arbitration_id=0x001, is_extended_id=True, data=bytes(8)))
    assert info.value.kind == "extended_id" and info.value.node_id is None
    with pytest.raises(MalformedFrame) as info:
        decode(can.Message(is_error_frame=True, is_extended_id=False))
    assert info.value.kind == "error_frame"


def test_clear_errors_accepts_the_0_6_identify_byte() -> None:
    assert decode(frame(0x018, "01")).message == ClearErrors()


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_encode_refuses_non_finite_floats(value: float) -> None:
    with pytest.raises(ValueError, match="non-finite"):
        encode(0, SetInputVel(value, 0.0))
    with pytest.raises(ValueError, match="non-finite"):
        encode(0, SetLimits(1.0, value))


def test_encode_refuses_out_of_range_integers() -> None:
    with pytest.raises(ValueError, match="out of range"):
        encode(0, SetAxisState(-1))
    with pytest.raises(ValueError, match="out of range"):
        encode(0, Heartbeat(1 << 32, 1))


def test_float32_roundtrip_rounds_like_the_device() -> None:
    decoded = decode(encode(0, SetInputVel(0.1, 0.0))).message
    assert isinstance(decoded, SetInputVel)
    assert decoded.velocity == pytest.approx(0.1, rel=1e-7) and decoded.velocity != 0.1


def test_error_and_state_names() -> None:
    assert axis_error_names(0) == ()
    assert axis_error_names(AxisError.WATCHDOG_TIMER_EXPIRED | AxisError.ESTOP_REQUESTED) == (
        "WATCHDOG_TIMER_EXPIRED",
        "ESTOP_REQUESTED",
    )
    assert axis_error_names(0x40 | 0x80000000) == ("MOTOR_FAILED", "UNKNOWN_0x80000000")
    # firmware 0.6: the watchdog bit moved; 0x800 no longer means it
    assert axis_error_names(0x01000000 | 0x800, watchdog_bit=0x01000000) == ("UNKNOWN_0x800", "WATCHDOG_TIMER_EXPIRED")
    assert axis_state_name(8) == "CLOSED_LOOP_CONTROL"
    assert axis_state_name(1) == "IDLE"
    assert axis_state_name(200) == "UNKNOWN_200"
