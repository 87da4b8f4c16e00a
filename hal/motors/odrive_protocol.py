"""ODrive "CAN Simple" codec: the one module both the motor driver and the ODrive twin use.

Layout of firmware 0.5.x (0.6 keeps every message used here; only the axis error bits moved):
an 11-bit arbitration id ``node_id << 5 | cmd_id`` (node 6 bits, command 5 bits), little-endian
payloads, float32 values in motor turns and turns/s (no SI here: the driver converts).

Messages used, with their payload layout:

======  ========================  ===========  =============================================
cmd     name                      sender       payload
======  ========================  ===========  =============================================
0x01    Heartbeat                 device       u32 axis_error, u8 axis_state, u8 motor_flags,
                                               u8 encoder_flags, u8 controller_flags (8 bytes)
0x02    Estop                     host         (empty)
0x07    Set_Axis_State            host         u32 requested_state
0x09    Get_Encoder_Estimates     device       f32 pos [turns], f32 vel [turns/s]
0x0B    Set_Controller_Mode       host         i32 control_mode, i32 input_mode
0x0D    Set_Input_Vel             host         f32 vel [turns/s], f32 torque_ff [Nm]
0x0F    Set_Limits                host         f32 vel_limit [turns/s], f32 current_limit [A]
0x17    Get_Bus_Voltage_Current   device       f32 voltage [V], f32 current [A]
0x18    Clear_Errors              host         (empty; 0.6 allows one "identify" byte)
======  ========================  ===========  =============================================

A Get_* message is requested by the host with a remote (RTR) frame, or an empty data frame, on
the same id; the device answers with the data frame. Decoding is direction-free: the command id
and the frame kind say which message it is, and each message class names its ``SENDER``.

`decode` never lets bad input escape as anything but `MalformedFrame`, whose ``kind`` is one of
`FRAME_FAULT_KINDS`; callers count by kind and drop the frame.
"""

from __future__ import annotations

import enum
import math
import struct
from dataclasses import astuple, dataclass
from typing import ClassVar, Final, Literal

import can

NODE_ID_BITS: Final = 6
CMD_ID_BITS: Final = 5
MAX_NODE_ID: Final = (1 << NODE_ID_BITS) - 1
MAX_CMD_ID: Final = (1 << CMD_ID_BITS) - 1

Sender = Literal["host", "device"]


class Cmd(enum.IntEnum):
    """CAN Simple command ids used by robotd."""

    HEARTBEAT = 0x01
    ESTOP = 0x02
    SET_AXIS_STATE = 0x07
    GET_ENCODER_ESTIMATES = 0x09
    SET_CONTROLLER_MODE = 0x0B
    SET_INPUT_VEL = 0x0D
    SET_LIMITS = 0x0F
    GET_BUS_VOLTAGE_CURRENT = 0x17
    CLEAR_ERRORS = 0x18


class AxisState(enum.IntEnum):
    """ODrive axis states (0.5.x numbering; 0.6 keeps IDLE = 1 and CLOSED_LOOP_CONTROL = 8)."""

    UNDEFINED = 0
    IDLE = 1
    STARTUP_SEQUENCE = 2
    FULL_CALIBRATION_SEQUENCE = 3
    MOTOR_CALIBRATION = 4
    SENSORLESS_CONTROL = 5
    ENCODER_INDEX_SEARCH = 6
    ENCODER_OFFSET_CALIBRATION = 7
    CLOSED_LOOP_CONTROL = 8
    LOCKIN_SPIN = 9
    ENCODER_DIR_FIND = 10
    HOMING = 11
    ENCODER_HALL_POLARITY_CALIBRATION = 12
    ENCODER_HALL_PHASE_CALIBRATION = 13


class ControlMode(enum.IntEnum):
    VOLTAGE_CONTROL = 0
    TORQUE_CONTROL = 1
    VELOCITY_CONTROL = 2
    POSITION_CONTROL = 3


class InputMode(enum.IntEnum):
    INACTIVE = 0
    PASSTHROUGH = 1
    VEL_RAMP = 2
    POS_FILTER = 3
    MIX_CHANNELS = 4
    TRAP_TRAJ = 5
    TORQUE_RAMP = 6
    MIRROR = 7


class AxisError(enum.IntFlag):
    """Axis error bits of firmware 0.5.x (the heartbeat's axis_error)."""

    NONE = 0
    INVALID_STATE = 0x1
    DC_BUS_UNDER_VOLTAGE = 0x2
    DC_BUS_OVER_VOLTAGE = 0x4
    CURRENT_MEASUREMENT_TIMEOUT = 0x8
    BRAKE_RESISTOR_DISARMED = 0x10
    MOTOR_DISARMED = 0x20
    MOTOR_FAILED = 0x40
    SENSORLESS_ESTIMATOR_FAILED = 0x80
    ENCODER_FAILED = 0x100
    CONTROLLER_FAILED = 0x200
    POS_CTRL_DURING_SENSORLESS = 0x400
    WATCHDOG_TIMER_EXPIRED = 0x800
    MIN_ENDSTOP_PRESSED = 0x1000
    MAX_ENDSTOP_PRESSED = 0x2000
    ESTOP_REQUESTED = 0x4000
    DC_BUS_UNDER_CURRENT = 0x8000
    DC_BUS_OVER_CURRENT = 0x10000
    HOMING_WITHOUT_ENDSTOP = 0x20000
    OVER_TEMP = 0x40000


WATCHDOG_ERROR_BIT_0_5: Final = int(AxisError.WATCHDOG_TIMER_EXPIRED)
WATCHDOG_ERROR_BIT_0_6: Final = 0x01000000


def axis_state_name(state: int) -> str:
    """Name of an axis state code, e.g. 8 -> "CLOSED_LOOP_CONTROL"; unknown codes -> "UNKNOWN_<n>"."""
    try:
        return AxisState(state).name
    except ValueError:
        return f"UNKNOWN_{state}"


def axis_error_names(bits: int, watchdog_bit: int = WATCHDOG_ERROR_BIT_0_5) -> tuple[str, ...]:
    """Names of the set axis error bits, lowest bit first, using the 0.5.x table.

    watchdog_bit: where this firmware reports WATCHDOG_TIMER_EXPIRED (0x800 in 0.5.x,
    0x01000000 in 0.6); that bit is named WATCHDOG_TIMER_EXPIRED and 0x800 loses its 0.5.x name
    when it differs. Bits without a name come back as "UNKNOWN_0x<hex>".
    """
    names: list[str] = []
    for position in range(32):
        bit = 1 << position
        if not bits & bit:
            continue
        if bit == watchdog_bit:
            names.append("WATCHDOG_TIMER_EXPIRED")
        elif bit == WATCHDOG_ERROR_BIT_0_5 or bit not in _AXIS_ERROR_BY_BIT:
            names.append(f"UNKNOWN_0x{bit:X}")
        else:
            names.append(_AXIS_ERROR_BY_BIT[bit])
    return tuple(names)


_AXIS_ERROR_BY_BIT: Final[dict[int, str]] = {
    int(member): str(member.name) for member in AxisError if int(member) != 0
}


def arbitration_id(node_id: int, cmd: int) -> int:
    """11-bit CAN id of a command for a node: node_id << 5 | cmd."""
    if not 0 <= node_id <= MAX_NODE_ID:
        raise ValueError(f"node_id must be 0..{MAX_NODE_ID}, got {node_id}")
    if not 0 <= cmd <= MAX_CMD_ID:
        raise ValueError(f"cmd must be 0..{MAX_CMD_ID}, got {cmd}")
    return (node_id << CMD_ID_BITS) | cmd


def split_arbitration_id(can_id: int) -> tuple[int, int]:
    """(node_id, cmd) of an 11-bit id."""
    return (can_id >> CMD_ID_BITS) & MAX_NODE_ID, can_id & MAX_CMD_ID


# --- messages ---------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Heartbeat:
    """Device status, cyclic (default every 100 ms). Flag bytes as in 0.5.x (0.6 renames them)."""

    CMD: ClassVar[Cmd] = Cmd.HEARTBEAT
    SENDER: ClassVar[Sender] = "device"
    LAYOUT: ClassVar[struct.Struct] = struct.Struct("<IBBBB")

    axis_error: int
    axis_state: int
    motor_flags: int = 0
    encoder_flags: int = 0
    controller_flags: int = 0


@dataclass(frozen=True, slots=True)
class Estop:
    """Emergency stop: the axis sets ESTOP_REQUESTED and disarms."""

    CMD: ClassVar[Cmd] = Cmd.ESTOP
    SENDER: ClassVar[Sender] = "host"
    LAYOUT: ClassVar[struct.Struct] = struct.Struct("<")


@dataclass(frozen=True, slots=True)
class SetAxisState:
    """Request an axis state (AxisState code)."""

    CMD: ClassVar[Cmd] = Cmd.SET_AXIS_STATE
    SENDER: ClassVar[Sender] = "host"
    LAYOUT: ClassVar[struct.Struct] = struct.Struct("<I")

    requested_state: int


@dataclass(frozen=True, slots=True)
class EncoderEstimates:
    """Motor position [turns] and velocity [turns/s], cyclic (default every 10 ms) or on request."""

    CMD: ClassVar[Cmd] = Cmd.GET_ENCODER_ESTIMATES
    SENDER: ClassVar[Sender] = "device"
    LAYOUT: ClassVar[struct.Struct] = struct.Struct("<ff")

    position: float
    velocity: float


@dataclass(frozen=True, slots=True)
class SetControllerMode:
    """Control mode (ControlMode code) and input mode (InputMode code)."""

    CMD: ClassVar[Cmd] = Cmd.SET_CONTROLLER_MODE
    SENDER: ClassVar[Sender] = "host"
    LAYOUT: ClassVar[struct.Struct] = struct.Struct("<ii")

    control_mode: int
    input_mode: int


@dataclass(frozen=True, slots=True)
class SetInputVel:
    """Velocity input [motor turns/s] and torque feed-forward [Nm]."""

    CMD: ClassVar[Cmd] = Cmd.SET_INPUT_VEL
    SENDER: ClassVar[Sender] = "host"
    LAYOUT: ClassVar[struct.Struct] = struct.Struct("<ff")

    velocity: float
    torque_ff: float = 0.0


@dataclass(frozen=True, slots=True)
class SetLimits:
    """Velocity limit [motor turns/s] and current limit [A]."""

    CMD: ClassVar[Cmd] = Cmd.SET_LIMITS
    SENDER: ClassVar[Sender] = "host"
    LAYOUT: ClassVar[struct.Struct] = struct.Struct("<ff")

    velocity_limit: float
    current_limit: float


@dataclass(frozen=True, slots=True)
class BusVoltageCurrent:
    """DC bus voltage [V] and current [A], on request."""

    CMD: ClassVar[Cmd] = Cmd.GET_BUS_VOLTAGE_CURRENT
    SENDER: ClassVar[Sender] = "device"
    LAYOUT: ClassVar[struct.Struct] = struct.Struct("<ff")

    voltage: float
    current: float


@dataclass(frozen=True, slots=True)
class ClearErrors:
    """Clear the axis errors (the axis stays in its state; re-arm with SetAxisState)."""

    CMD: ClassVar[Cmd] = Cmd.CLEAR_ERRORS
    SENDER: ClassVar[Sender] = "host"
    LAYOUT: ClassVar[struct.Struct] = struct.Struct("<")


REQUESTABLE: Final[frozenset[Cmd]] = frozenset({Cmd.GET_ENCODER_ESTIMATES, Cmd.GET_BUS_VOLTAGE_CURRENT})


@dataclass(frozen=True, slots=True)
class GetRequest:
    """Host request for a Get_* message: a remote frame (DLC = the answer's length) or, with
    remote=False, an empty data frame on the same id."""

    SENDER: ClassVar[Sender] = "host"

    cmd: Cmd
    remote: bool = True

    def __post_init__(self) -> None:
        if self.cmd not in REQUESTABLE:
            raise ValueError(f"{Cmd(self.cmd).name} cannot be requested; requestable: {sorted(REQUESTABLE)}")


DataMessage = (
    Heartbeat
    | Estop
    | SetAxisState
    | EncoderEstimates
    | SetControllerMode
    | SetInputVel
    | SetLimits
    | BusVoltageCurrent
    | ClearErrors
)
Message = DataMessage | GetRequest

_DATA_MESSAGES: Final[dict[int, type[DataMessage]]] = {
    int(cls.CMD): cls
    for cls in (
        Heartbeat,
        Estop,
        SetAxisState,
        EncoderEstimates,
        SetControllerMode,
        SetInputVel,
        SetLimits,
        BusVoltageCurrent,
        ClearErrors,
    )
}
_FLOAT_MESSAGES: Final = (EncoderEstimates, SetInputVel, SetLimits, BusVoltageCurrent)
_CLEAR_ERRORS_LENGTHS: Final = (0, 1)


# --- encode -----------------------------------------------------------------------------------


def encode(node_id: int, message: Message) -> can.Message:
    """The CAN frame carrying `message` to or from `node_id` (standard 11-bit id).

    Raises ValueError for a node id out of range, a non-finite float or an integer that does
    not fit its field: nothing invalid is put on the bus.
    """
    if isinstance(message, GetRequest):
        answer_length = _DATA_MESSAGES[int(message.cmd)].LAYOUT.size
        return can.Message(
            arbitration_id=arbitration_id(node_id, message.cmd),
            is_extended_id=False,
            is_remote_frame=message.remote,
            dlc=answer_length if message.remote else 0,
        )
    values = astuple(message)
    if isinstance(message, _FLOAT_MESSAGES) and not all(math.isfinite(v) for v in values):
        raise ValueError(f"{type(message).__name__} carries a non-finite value: {values}")
    try:
        payload = message.LAYOUT.pack(*values)
    except struct.error as exc:
        raise ValueError(f"{type(message).__name__} field out of range: {values}") from exc
    return can.Message(
        arbitration_id=arbitration_id(node_id, message.CMD),
        is_extended_id=False,
        data=payload,
    )


# --- decode -----------------------------------------------------------------------------------

FrameFaultKind = Literal[
    "error_frame", "extended_id", "unknown_command", "unexpected_remote", "wrong_length", "non_finite"
]
FRAME_FAULT_KINDS: Final[tuple[FrameFaultKind, ...]] = (
    "error_frame",
    "extended_id",
    "unknown_command",
    "unexpected_remote",
    "wrong_length",
    "non_finite",
)


class MalformedFrame(ValueError):
    """A frame that is not a valid CAN Simple message; `kind` says why, `node_id` whose id it
    carried (None for error frames and extended ids)."""

    def __init__(self, kind: FrameFaultKind, detail: str, node_id: int | None = None) -> None:
        super().__init__(f"{kind}: {detail}")
        self.kind: FrameFaultKind = kind
        self.node_id = node_id


@dataclass(frozen=True, slots=True)
class Decoded:
    """A decoded frame: the node id its arbitration id carries, and the message."""

    node_id: int
    message: Message


def decode(frame: can.Message) -> Decoded:
    """Decode one CAN frame, in either direction.

    Raises MalformedFrame (kind in FRAME_FAULT_KINDS) for error frames, 29-bit ids, unknown
    command ids, remote frames for a message that cannot be requested, a payload whose length is
    not the message's, and NaN or infinite float payloads.
    """
    if frame.is_error_frame:
        raise MalformedFrame("error_frame", "CAN error frame")
    if frame.is_extended_id:
        raise MalformedFrame("extended_id", f"29-bit id 0x{frame.arbitration_id:08X} is not CAN Simple")
    node_id, cmd = split_arbitration_id(frame.arbitration_id)
    cls = _DATA_MESSAGES.get(cmd)
    if cls is None:
        raise MalformedFrame("unknown_command", f"command 0x{cmd:02X}", node_id)
    if frame.is_remote_frame:
        if cmd not in REQUESTABLE:
            raise MalformedFrame("unexpected_remote", f"remote frame for {cls.__name__}", node_id)
        return Decoded(node_id, GetRequest(Cmd(cmd), remote=True))
    data = bytes(frame.data)
    if frame.dlc != len(data):
        raise MalformedFrame("wrong_length", f"DLC {frame.dlc} but {len(data)} data bytes", node_id)
    if cmd in REQUESTABLE and not data:
        return Decoded(node_id, GetRequest(Cmd(cmd), remote=False))
    if cls is ClearErrors:
        if len(data) not in _CLEAR_ERRORS_LENGTHS:
            raise MalformedFrame("wrong_length", f"ClearErrors with {len(data)} bytes", node_id)
        return Decoded(node_id, ClearErrors())
    if len(data) != cls.LAYOUT.size:
        raise MalformedFrame(
            "wrong_length", f"{cls.__name__} needs {cls.LAYOUT.size} bytes, got {len(data)}", node_id
        )
    values = cls.LAYOUT.unpack(data)
    if cls in _FLOAT_MESSAGES and not all(math.isfinite(v) for v in values):
        raise MalformedFrame("non_finite", f"{cls.__name__} payload {values}", node_id)
    return Decoded(node_id, cls(*values))
