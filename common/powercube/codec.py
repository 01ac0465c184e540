"""PowerCube (M5) CAN frame codec: the subset of powercube-protocol.md §0.

Pure code, no I/O. One definition of layouts and bit meanings (identifiers:
`powercube.ids`), shared by arm_bridge (host side), sim_arm's emulated
modules (module side), the benches, the tests and the CAN-log tools.

Frames are `Frame(arbitration_id, data)`; `decode_*` also accept a
`can.Message` (anything with `.arbitration_id` and `.data`). Every decoder
returns a typed result or raises a `DecodeError` subclass that says exactly
what was wrong: `WrongId`, `WrongDlc`, `WrongEcho`, `BadPayload`.

Byte layout (all frames): byte0 = command, byte1 = parameter or motion id,
bytes 2.. = little-endian payload; the CAN DLC carries the length.
Choices where the public drivers disagree (see README):
* broadcasts are sent as 1 byte `[cmd]` (KTH), decoded from 1 byte or
  libm5api's 2-byte `[cmd, 0]`;
* the plain motion ack is `0B mid 64` (RobWork's third byte), decoded from
  2 or 3 bytes; the set-parameter ack is `08 pid`;
* the short state's NOT_OK is RobWork's: ERROR or HALTED or not HOME_OK.
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Any, NamedTuple, Union

from . import ids

MAX_DLC = 8         # classic CAN: at most 8 data bytes a frame

# ---------------------------------------------------------------- commands
CMD_RESET = 0x00
CMD_HOME = 0x01
CMD_HALT = 0x02
CMD_WATCHDOG = 0x07
CMD_SET_PARAM = 0x08
CMD_GET_PARAM = 0x0A
CMD_SET_MOTION = 0x0B
CMD_START_MOTION = 0x0F
SIMPLE_COMMANDS = (CMD_RESET, CMD_HOME, CMD_HALT)
BROADCAST_COMMANDS = (CMD_RESET, CMD_HOME, CMD_HALT, CMD_WATCHDOG, CMD_START_MOTION)
COMMAND_NAMES = {CMD_RESET: "RESET", CMD_HOME: "HOME", CMD_HALT: "HALT",
                 CMD_WATCHDOG: "WATCHDOG", CMD_SET_PARAM: "SET_PARAM",
                 CMD_GET_PARAM: "GET_PARAM", CMD_SET_MOTION: "SET_MOTION",
                 CMD_START_MOTION: "START_MOTION"}
SIMPLE_MOTION_ACK_TAIL = 0x64

# Motions: plain id, extended-ack id.
FRAMP, FRAMP_EXT = 0x04, 0x0E
FSTEP, FSTEP_EXT = 0x06, 0x10
FVEL, FVEL_EXT = 0x07, 0x11
FCUR, FCUR_EXT = 0x08, 0x12
MOTION_KIND = {FRAMP: "ramp", FRAMP_EXT: "ramp", FSTEP: "step", FSTEP_EXT: "step",
               FVEL: "velocity", FVEL_EXT: "velocity", FCUR: "current", FCUR_EXT: "current"}
EXTENDED_MOTIONS = (FRAMP_EXT, FSTEP_EXT, FVEL_EXT, FCUR_EXT)
EXTENDED_OF = {FRAMP: FRAMP_EXT, FSTEP: FSTEP_EXT, FVEL: FVEL_EXT, FCUR: FCUR_EXT}

# Parameters.
P_GEAR_RATIO = 0x01
P_SERIAL = 0x1A
P_VERSION = 0x1D
P_DIO = 0x26
P_STATE = 0x27
P_CONFIG = 0x39
P_POSITION = 0x3C
P_VELOCITY = 0x41
P_MIN_POS = 0x45
P_MAX_POS = 0x46
P_MAX_VEL = 0x48
P_MAX_ACC = 0x4A
P_MAX_CUR = 0x4C
P_CURRENT = 0x4D
P_TARGET_POS = 0x4E
P_RAMP_VEL = 0x4F
P_RAMP_ACC = 0x50
P_SETUP = 0x58
P_POS_STATE_DIO = 0x62

_F32, _U32, _U16 = "<f", "<I", "<H"
# pid -> (name, struct format or "psd" for 0x62, writable)
PARAMS: dict[int, tuple[str, str, bool]] = {
    P_GEAR_RATIO: ("gear_ratio", _F32, False),
    P_SERIAL: ("serial", _U32, False),
    P_VERSION: ("version", _U16, False),
    P_DIO: ("dio", _U32, True),
    P_STATE: ("state", _U32, False),
    P_CONFIG: ("config", _U32, True),
    P_POSITION: ("position", _F32, False),
    P_VELOCITY: ("velocity", _F32, False),
    P_MIN_POS: ("min_position", _F32, True),
    P_MAX_POS: ("max_position", _F32, True),
    P_MAX_VEL: ("max_velocity", _F32, True),
    P_MAX_ACC: ("max_acceleration", _F32, True),
    P_MAX_CUR: ("max_current", _F32, True),
    P_CURRENT: ("current", _F32, False),
    P_TARGET_POS: ("target_position", _F32, False),
    P_RAMP_VEL: ("ramp_velocity", _F32, True),
    P_RAMP_ACC: ("ramp_acceleration", _F32, True),
    P_SETUP: ("setup", _U32, False),
    P_POS_STATE_DIO: ("position_state_dio", "psd", False),
}

# State word (parameter 0x27).
STATE_BITS = {
    "ERROR": 0x00000001, "HOME_OK": 0x00000002, "HALTED": 0x00000004,
    "POWERFAULT": 0x00000008, "TOW_ERROR": 0x00000010, "COMM_ERROR": 0x00000020,
    "SWR": 0x00000040, "SW1": 0x00000080, "SW2": 0x00000100,
    "BRAKEACTIVE": 0x00000200, "CURLIMIT": 0x00000400, "MOTION": 0x00000800,
    "RAMP_ACC": 0x00001000, "RAMP_STEADY": 0x00002000, "RAMP_DEC": 0x00004000,
    "RAMP_END": 0x00008000, "INPROGRESS": 0x00010000, "FULLBUFFER": 0x00020000,
    "POW_VOLT_ERR": 0x00040000, "POW_FET_TEMP": 0x00080000,
    "POW_WDG_TEMP": 0x00100000, "POW_SHORTCUR": 0x00200000,
    "POW_HALLERR": 0x00400000, "POW_INTEGRALERR": 0x00800000,
    "CPU_OVERLOAD": 0x01000000, "BEYOND_HARD": 0x02000000,
    "BEYOND_SOFT": 0x04000000, "POW_SETUP_ERR": 0x08000000,
}
ST_ERROR = STATE_BITS["ERROR"]
ST_HOME_OK = STATE_BITS["HOME_OK"]
ST_HALTED = STATE_BITS["HALTED"]
ST_POWERFAULT = STATE_BITS["POWERFAULT"]
ST_COMM_ERROR = STATE_BITS["COMM_ERROR"]
ST_CURLIMIT = STATE_BITS["CURLIMIT"]
ST_MOTION = STATE_BITS["MOTION"]
ST_RAMP_ACC = STATE_BITS["RAMP_ACC"]
ST_RAMP_STEADY = STATE_BITS["RAMP_STEADY"]
ST_RAMP_DEC = STATE_BITS["RAMP_DEC"]
ST_RAMP_END = STATE_BITS["RAMP_END"]
ST_INPROGRESS = STATE_BITS["INPROGRESS"]
ST_BEYOND_SOFT = STATE_BITS["BEYOND_SOFT"]
# Every bit that means "this module cannot be driven": the bridge faults on it.
ST_FAULT_MASK = (ST_ERROR | ST_HALTED | ST_POWERFAULT | STATE_BITS["TOW_ERROR"]
                 | ST_COMM_ERROR | ST_BEYOND_SOFT | STATE_BITS["BEYOND_HARD"]
                 | 0x00FC0000)  # POW_* sub-flags

# Short state byte (extended acks and 0x62).
SS_NOT_OK = 0x01
SS_SWR = 0x02
SS_SW1 = 0x04
SS_SW2 = 0x08
SS_MOTION = 0x10
SS_RAMP_END = 0x20
SS_INPROGRESS = 0x40
SS_FULLBUFFER = 0x80
SHORT_STATE_BITS = {"NOT_OK": SS_NOT_OK, "SWR": SS_SWR, "SW1": SS_SW1, "SW2": SS_SW2,
                    "MOTION": SS_MOTION, "RAMP_END": SS_RAMP_END,
                    "INPROGRESS": SS_INPROGRESS, "FULLBUFFER": SS_FULLBUFFER}

# Config word (parameter 0x39).
CFG_BRAKE_PRESENT = 0x00000008
CFG_DISABLE_ON_HALT = 0x00800000
CFG_WATCHDOG_ENABLE = 0x01000000
CFG_DISABLE_ACK = 0x04000000
CFG_SYNC_MOTION = 0x08000000


def dio_byte(dio_word: int) -> int:
    """The DIO byte of extended acks and 0x62 (inputs 0..3, outputs 4..7) of a DIO word (0x26)."""
    return dio_word & 0xFF


def state_names(word: int) -> list[str]:
    return [name for name, bit in STATE_BITS.items() if word & bit]


def describe_state(word: int) -> str:
    """`0x00000806 (HOME_OK|HALTED|MOTION)`."""
    return f"0x{word:08X} ({'|'.join(state_names(word)) or 'none'})"


def short_state_names(byte: int) -> list[str]:
    return [name for name, bit in SHORT_STATE_BITS.items() if byte & bit]


def short_state_of(word: int) -> int:
    """The short state byte a module reports for its state word."""
    s = 0
    if word & (ST_ERROR | ST_HALTED) or not word & ST_HOME_OK:
        s |= SS_NOT_OK
    for sbit, name in ((SS_SWR, "SWR"), (SS_SW1, "SW1"), (SS_SW2, "SW2"),
                       (SS_MOTION, "MOTION"), (SS_RAMP_END, "RAMP_END"),
                       (SS_INPROGRESS, "INPROGRESS"), (SS_FULLBUFFER, "FULLBUFFER")):
        if word & STATE_BITS[name]:
            s |= sbit
    return s


# ---------------------------------------------------------------- frames
class Frame(NamedTuple):
    arbitration_id: int
    data: bytes

    @property
    def dlc(self) -> int:
        return len(self.data)

    def to_message(self, timestamp: float = 0.0):
        import can  # can.Message is a plain value object; no bus is opened here
        return can.Message(arbitration_id=self.arbitration_id, data=self.data,
                           is_extended_id=False, is_fd=False, timestamp=timestamp)

    def hex(self) -> str:
        return f"{self.arbitration_id:03X}: {self.data.hex(' ').upper()}"


def as_frame(msg: Any) -> Frame:
    return msg if isinstance(msg, Frame) else Frame(int(msg.arbitration_id), bytes(msg.data))


class DecodeError(ValueError):
    """A frame that is not a valid frame of the subset; the message says why."""


class WrongId(DecodeError):
    pass


class WrongDlc(DecodeError):
    pass


class WrongEcho(DecodeError):
    pass


class BadPayload(DecodeError):
    pass


def _f32(value: float) -> bytes:
    return struct.pack(_F32, value)


def pack_param(pid: int, value: Any) -> bytes:
    """Payload bytes of parameter `pid` (0x62 takes (position, short_state, dio))."""
    if pid not in PARAMS:
        raise ValueError(f"parameter 0x{pid:02X} is not in the rig's subset")
    fmt = PARAMS[pid][1]
    if fmt == "psd":
        pos, state, dio = value
        return struct.pack("<fBB", pos, state, dio)
    return struct.pack(fmt, value)


def param_size(pid: int) -> int:
    fmt = PARAMS[pid][1]
    return 6 if fmt == "psd" else struct.calcsize(fmt)


def unpack_param(pid: int, payload: bytes):
    fmt = PARAMS[pid][1]
    if fmt == "psd":
        return PositionStateDio(*struct.unpack("<fBB", payload))
    return struct.unpack(fmt, payload)[0]


# ---------------------------------------------------------------- host → module encoders
def reset(module_id: int) -> Frame:
    return Frame(ids.set_id(module_id), bytes([CMD_RESET]))


def home(module_id: int) -> Frame:
    return Frame(ids.set_id(module_id), bytes([CMD_HOME]))


def halt(module_id: int) -> Frame:
    return Frame(ids.set_id(module_id), bytes([CMD_HALT]))


def broadcast(command: int) -> Frame:
    if command not in BROADCAST_COMMANDS:
        raise ValueError(f"command 0x{command:02X} is not a broadcast command")
    return Frame(ids.ID_ALL, bytes([command]))


def watchdog_refresh() -> Frame:
    return broadcast(CMD_WATCHDOG)


def start_motion() -> Frame:
    return broadcast(CMD_START_MOTION)


def halt_all() -> Frame:
    return broadcast(CMD_HALT)


def get_param(module_id: int, pid: int) -> Frame:
    fid = ids.get_id(module_id)
    if pid not in PARAMS:
        raise ValueError(f"parameter 0x{pid:02X} is not in the rig's subset")
    return Frame(fid, bytes([CMD_GET_PARAM, pid]))


def set_param(module_id: int, pid: int, value: Any) -> Frame:
    fid = ids.set_id(module_id)
    if pid not in PARAMS or not PARAMS[pid][2]:
        raise ValueError(f"parameter 0x{pid:02X} is not writable")
    return Frame(fid, bytes([CMD_SET_PARAM, pid]) + pack_param(pid, value))


def set_motion(module_id: int, motion: int, value: float, time_ms: int | None = None) -> Frame:
    """FRAMP/FVEL/FCUR (f32 value) or FSTEP (f32 position + u16 time in ms)."""
    fid = ids.set_id(module_id)
    if motion not in MOTION_KIND:
        raise ValueError(f"motion 0x{motion:02X} is not in the rig's subset")
    if not math.isfinite(value):
        raise ValueError(f"motion value {value!r} is not finite")
    payload = _f32(value)
    if MOTION_KIND[motion] == "step":
        if time_ms is None or not 0 <= time_ms <= 0xFFFF:
            raise ValueError("FSTEP needs a time in ms (0..65535)")
        payload += struct.pack(_U16, time_ms)
    elif time_ms is not None:
        raise ValueError("only FSTEP takes a time")
    return Frame(fid, bytes([CMD_SET_MOTION, motion]) + payload)


# ---------------------------------------------------------------- module → host encoders
def ack_command(module_id: int, command: int) -> Frame:
    return Frame(ids.reply_id(module_id), bytes([command]))


def ack_get(module_id: int, pid: int, value: Any) -> Frame:
    return Frame(ids.reply_id(module_id), bytes([CMD_GET_PARAM, pid]) + pack_param(pid, value))


def ack_set(module_id: int, pid: int) -> Frame:
    return Frame(ids.reply_id(module_id), bytes([CMD_SET_PARAM, pid]))


def ack_motion(module_id: int, motion: int, position: float | None = None,
               short_state: int = 0, dio: int = 0) -> Frame:
    """Extended ids get `0B mid <f32 pos> <short state> <dio>`, plain ids `0B mid 64`."""
    fid = ids.reply_id(module_id)
    if motion in EXTENDED_MOTIONS:
        return Frame(fid, bytes([CMD_SET_MOTION, motion]) + struct.pack("<fBB", position, short_state, dio))
    return Frame(fid, bytes([CMD_SET_MOTION, motion, SIMPLE_MOTION_ACK_TAIL]))


# ---------------------------------------------------------------- decoded results
@dataclass(frozen=True)
class PositionStateDio:
    position: float
    short_state: int
    dio: int


# Requests (what a module receives). module_id is None for a broadcast.
@dataclass(frozen=True)
class Command:
    module_id: int | None
    command: int


@dataclass(frozen=True)
class GetParam:
    module_id: int
    param: int


@dataclass(frozen=True)
class SetParam:
    module_id: int
    param: int
    value: Any


@dataclass(frozen=True)
class SetMotion:
    module_id: int
    motion: int
    value: float
    time_ms: int | None = None

    @property
    def kind(self) -> str:
        return MOTION_KIND[self.motion]

    @property
    def extended(self) -> bool:
        return self.motion in EXTENDED_MOTIONS


Request = Union[Command, GetParam, SetParam, SetMotion]


# Replies (what the host receives).
@dataclass(frozen=True)
class CommandAck:
    module_id: int
    command: int


@dataclass(frozen=True)
class ParamValue:
    module_id: int
    param: int
    value: Any


@dataclass(frozen=True)
class SetParamAck:
    module_id: int
    param: int


@dataclass(frozen=True)
class MotionAck:
    """position/short_state/dio are None for a plain (non-extended) ack."""
    module_id: int
    motion: int
    position: float | None = None
    short_state: int | None = None
    dio: int | None = None


Reply = Union[CommandAck, ParamValue, SetParamAck, MotionAck]


# ---------------------------------------------------------------- decoders
def _need_dlc(frame: Frame, allowed: tuple[int, ...], what: str) -> None:
    if frame.dlc not in allowed:
        want = " or ".join(str(n) for n in allowed)
        raise WrongDlc(f"{frame.hex()}: {what} needs DLC {want}, got {frame.dlc}")


def _finite(frame: Frame, value: float, what: str) -> float:
    if not math.isfinite(value):
        raise BadPayload(f"{frame.hex()}: {what} is {value!r}, not a finite float")
    return value


def decode_request(msg: Any) -> Request:
    """A host→module frame (set, get or broadcast id) as a typed request."""
    frame = as_frame(msg)
    fid = frame.arbitration_id
    if frame.dlc == 0:
        raise WrongDlc(f"{frame.hex()}: empty frame")
    cmd = frame.data[0]
    kind = ids.kind_of(fid)
    if kind is ids.IdKind.BROADCAST:
        if cmd not in BROADCAST_COMMANDS:
            raise BadPayload(f"{frame.hex()}: command 0x{cmd:02X} is not a broadcast command")
        _need_dlc(frame, (1, 2), "a broadcast")
        if frame.dlc == 2 and frame.data[1] != 0:
            raise BadPayload(f"{frame.hex()}: broadcast second byte must be 0")
        return Command(None, cmd)
    mid = ids.module_of(fid)
    if kind is ids.IdKind.GET:
        if cmd != CMD_GET_PARAM:
            raise BadPayload(f"{frame.hex()}: get-param id carries command 0x{cmd:02X}, "
                             f"not 0x{CMD_GET_PARAM:02X}")
        _need_dlc(frame, (2,), "get-param")
        pid = frame.data[1]
        if pid not in PARAMS:
            raise BadPayload(f"{frame.hex()}: unknown parameter 0x{pid:02X}")
        return GetParam(mid, pid)
    if kind is not ids.IdKind.SET:
        raise WrongId(f"{frame.hex()}: id 0x{fid:03X} is not a host→module id ({ids.HOST_IDS})")
    if cmd in SIMPLE_COMMANDS:
        _need_dlc(frame, (1, 2), COMMAND_NAMES[cmd])
        return Command(mid, cmd)
    if cmd == CMD_WATCHDOG:  # KTH arms a module's watchdog with a PUT 0x07
        _need_dlc(frame, (1, 2), "watchdog")
        return Command(mid, cmd)
    if cmd == CMD_SET_PARAM:
        if frame.dlc < 2:
            raise WrongDlc(f"{frame.hex()}: set-param needs a parameter id")
        pid = frame.data[1]
        if pid not in PARAMS:
            raise BadPayload(f"{frame.hex()}: unknown parameter 0x{pid:02X}")
        _need_dlc(frame, (2 + param_size(pid),), f"set-param 0x{pid:02X}")
        value = unpack_param(pid, frame.data[2:])
        if PARAMS[pid][1] == _F32:
            _finite(frame, value, f"parameter 0x{pid:02X}")
        return SetParam(mid, pid, value)
    if cmd == CMD_SET_MOTION:
        if frame.dlc < 2:
            raise WrongDlc(f"{frame.hex()}: set-motion needs a motion id")
        motion = frame.data[1]
        if motion not in MOTION_KIND:
            raise BadPayload(f"{frame.hex()}: unknown motion 0x{motion:02X}")
        if MOTION_KIND[motion] == "step":
            _need_dlc(frame, (8,), "FSTEP")
            value, time_ms = struct.unpack("<fH", frame.data[2:8])
        else:
            _need_dlc(frame, (6,), MOTION_KIND[motion])
            value, time_ms = struct.unpack(_F32, frame.data[2:6])[0], None
        return SetMotion(mid, motion, _finite(frame, value, "motion value"), time_ms)
    raise BadPayload(f"{frame.hex()}: unknown command 0x{cmd:02X}")


def decode_reply(msg: Any, module_id: int | None = None, expect: Request | None = None) -> Reply:
    """A module→host frame (a reply id) as a typed reply.

    `module_id`: the module that must have sent it (else WrongId). `expect`:
    the request it answers; its command/parameter/motion must be echoed
    (else WrongEcho).
    """
    frame = as_frame(msg)
    fid = frame.arbitration_id
    if not ids.is_reply_id(fid):
        raise WrongId(f"{frame.hex()}: id 0x{fid:03X} is not a reply id ({ids.REPLY_IDS})")
    mid = ids.module_of(fid)
    if module_id is None and expect is not None:
        module_id = expect.module_id
    if module_id is not None and mid != module_id:
        raise WrongId(f"{frame.hex()}: reply from module {mid}, expected module {module_id}")
    if frame.dlc == 0:
        raise WrongDlc(f"{frame.hex()}: empty reply")
    cmd = frame.data[0]
    if expect is not None:
        _check_echo(frame, expect)
    if cmd in SIMPLE_COMMANDS or cmd == CMD_WATCHDOG:
        _need_dlc(frame, (1, 2), f"{COMMAND_NAMES[cmd]} ack")
        return CommandAck(mid, cmd)
    if frame.dlc < 2:
        raise WrongDlc(f"{frame.hex()}: reply to command 0x{cmd:02X} needs at least 2 bytes")
    sub = frame.data[1]
    if cmd == CMD_GET_PARAM:
        if sub not in PARAMS:
            raise BadPayload(f"{frame.hex()}: unknown parameter 0x{sub:02X}")
        _need_dlc(frame, (2 + param_size(sub),), f"value of parameter 0x{sub:02X}")
        value = unpack_param(sub, frame.data[2:])
        if PARAMS[sub][1] == _F32:
            _finite(frame, value, f"parameter 0x{sub:02X}")
        elif isinstance(value, PositionStateDio):
            _finite(frame, value.position, "position")
        return ParamValue(mid, sub, value)
    if cmd == CMD_SET_PARAM:
        _need_dlc(frame, (2,), "set-param ack")
        return SetParamAck(mid, sub)
    if cmd == CMD_SET_MOTION:
        if sub not in MOTION_KIND:
            raise BadPayload(f"{frame.hex()}: unknown motion 0x{sub:02X}")
        if sub in EXTENDED_MOTIONS:
            _need_dlc(frame, (8,), "extended motion ack")
            pos, state, dio = struct.unpack("<fBB", frame.data[2:8])
            return MotionAck(mid, sub, _finite(frame, pos, "position"), state, dio)
        _need_dlc(frame, (2, 3), "motion ack")
        return MotionAck(mid, sub)
    raise BadPayload(f"{frame.hex()}: unknown reply command 0x{cmd:02X}")


def echo_of(request: Request) -> bytes:
    """The leading bytes every reply to `request` starts with (its command, and
    its parameter or motion id where it has one)."""
    if isinstance(request, Command):
        return bytes([request.command])
    if isinstance(request, GetParam):
        return bytes([CMD_GET_PARAM, request.param])
    if isinstance(request, SetParam):
        return bytes([CMD_SET_PARAM, request.param])
    return bytes([CMD_SET_MOTION, request.motion])


ECHO_LENGTHS = (2, 1)   # bytes an echo can have, longest first


def _check_echo(frame: Frame, expect: Request) -> None:
    want = echo_of(expect)
    got = frame.data[:len(want)]
    if got != want:
        raise WrongEcho(f"{frame.hex()}: echo {got.hex(' ').upper()} does not answer "
                        f"request {want.hex(' ').upper()}")


def reply_for(request: Request) -> tuple[int, bytes]:
    """(reply arbitration id, echoed bytes) by which a reply to `request` is recognised."""
    return ids.reply_id(request.module_id), echo_of(request)


def reply_keys(msg: Any) -> tuple[tuple[int, bytes], ...]:
    """The `reply_for` keys a received frame could match, longest echo first."""
    data = bytes(msg.data)
    return tuple((msg.arbitration_id, data[:n]) for n in ECHO_LENGTHS)


def answers(msg: Any, request: Request) -> bool:
    """Whether a frame is on the reply id of `request` and echoes it (its payload unchecked)."""
    reply_id, echo = reply_for(request)
    return msg.arbitration_id == reply_id and bytes(msg.data[:len(echo)]) == echo
