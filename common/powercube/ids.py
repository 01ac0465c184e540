"""CAN identifiers of the PowerCube protocol: the one place for id arithmetic.

A module's id (1..31) is added to a base (powercube-protocol.md §2):

    ID_SET + m   host→module: commands, set-parameter, motion   0x0E1..0x0FF
    ID_GET + m   host→module: get-parameter                     0x0C1..0x0DF
    ID_ACK + m   module→host: every reply                       0x0A1..0x0BF
    ID_ALL       host→all modules: broadcast, never answered    0x100

Every other 11-bit id is foreign to the protocol. Nothing outside this
package adds, subtracts or masks ids: it asks `set_id`, `get_id`,
`reply_id`, `module_of`, `kind_of` and the predicates below.
"""
from __future__ import annotations

from enum import Enum

ID_SET = 0x0E0      # libm5api MSGID_SET / RobWork CMDPUT
ID_GET = 0x0C0      # MSGID_GET / CMDGET
ID_ACK = 0x0A0      # MSGID_ACK / CMDACK
ID_ALL = 0x100      # MSGID_ALL / CMDALL
MIN_MODULE, MAX_MODULE = 1, 31
MODULE_IDS = range(MIN_MODULE, MAX_MODULE + 1)
STANDARD_IDS = range(0x800)   # every 11-bit identifier a classic CAN frame can carry


class IdKind(str, Enum):
    """Which range an arbitration id belongs to."""
    SET = "set"               # host→module, commands / set-parameter / motion
    GET = "get"               # host→module, get-parameter
    REPLY = "reply"           # module→host
    BROADCAST = "broadcast"   # host→all modules
    FOREIGN = "foreign"       # not a PowerCube id


_BASES = ((ID_SET, IdKind.SET), (ID_GET, IdKind.GET), (ID_ACK, IdKind.REPLY))
HOST_KINDS = (IdKind.SET, IdKind.GET, IdKind.BROADCAST)


def check_module(module_id: int) -> None:
    if module_id not in MODULE_IDS:
        raise ValueError(f"module id {module_id} outside {MIN_MODULE}..{MAX_MODULE}")


def set_id(module_id: int) -> int:
    """The id a module receives commands, set-parameter and motion frames on."""
    check_module(module_id)
    return ID_SET + module_id


def get_id(module_id: int) -> int:
    """The id a module receives get-parameter requests on."""
    check_module(module_id)
    return ID_GET + module_id


def reply_id(module_id: int) -> int:
    """The id every reply of a module comes on."""
    check_module(module_id)
    return ID_ACK + module_id


def _classify(arbitration_id: int) -> tuple[IdKind, int | None]:
    if arbitration_id == ID_ALL:
        return IdKind.BROADCAST, None
    for base, kind in _BASES:
        if base + MIN_MODULE <= arbitration_id <= base + MAX_MODULE:
            return kind, arbitration_id - base
    return IdKind.FOREIGN, None


# Every standard id classified once: the bridge and the modules ask for each frame they read.
_TABLE = tuple(_classify(fid) for fid in STANDARD_IDS)
_NOT_STANDARD = (IdKind.FOREIGN, None)


def kind_of(arbitration_id: int) -> IdKind:
    return (_TABLE[arbitration_id] if 0 <= arbitration_id < len(_TABLE) else _NOT_STANDARD)[0]


def module_of(arbitration_id: int) -> int | None:
    """The module a set, get or reply id belongs to; None for a broadcast or a foreign id."""
    return (_TABLE[arbitration_id] if 0 <= arbitration_id < len(_TABLE) else _NOT_STANDARD)[1]


def is_host_id(arbitration_id: int) -> bool:
    """A host→module id: set, get or broadcast."""
    return kind_of(arbitration_id) in HOST_KINDS


def is_reply_id(arbitration_id: int) -> bool:
    return kind_of(arbitration_id) is IdKind.REPLY


def is_foreign_id(arbitration_id: int) -> bool:
    return kind_of(arbitration_id) is IdKind.FOREIGN


def addressed_to(arbitration_id: int, module_id: int) -> bool:
    """Whether module `module_id` must read a host frame on this id (its own ids or the broadcast)."""
    return arbitration_id in (ID_ALL, ID_SET + module_id, ID_GET + module_id)


def span(kind: IdKind) -> str:
    """The ids of a range as text: `0x0E1..0x0FF`, `0x100`."""
    if kind is IdKind.BROADCAST:
        return f"0x{ID_ALL:03X}"
    base = {k: b for b, k in _BASES}[kind]
    return f"0x{base + MIN_MODULE:03X}..0x{base + MAX_MODULE:03X}"


HOST_IDS = ", ".join(span(k) for k in (IdKind.GET, IdKind.SET, IdKind.BROADCAST))   # for messages
REPLY_IDS = span(IdKind.REPLY)


def host_ids() -> list[int]:
    """Every id a host sends on (set, get, broadcast)."""
    return [i for i in STANDARD_IDS if is_host_id(i)]


def reply_ids() -> list[int]:
    """Every id a module replies on."""
    return [i for i in STANDARD_IDS if is_reply_id(i)]
