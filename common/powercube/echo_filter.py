"""A kernel socket filter that keeps a udp_multicast bus from waking its
process for the frames of its own side of the protocol.

A SocketCAN socket does not get its own frames back (CAN_RAW_RECV_OWN_MSGS
is off by default), nor does a real adapter's driver; python-can's
udp_multicast delivers every datagram to every member of the group, the
sender included. So the bridge read each of its requests back and the
emulated modules each of their replies: half of what either process read,
each read a wake-up of its CAN thread (bench/RESULTS.md, "own echoes").

`attach(bus, dropped_ids)` puts a classic BPF program on the bus's socket
(SO_ATTACH_FILTER) that drops a datagram only when it is, byte for byte, a
standard data frame (not extended, not remote, not an error frame) on one
of `dropped_ids`, laid out as the installed python-can packs one: the
layout is read off `pack_message` itself, not written down here. Anything
else (another layout, an extended, remote or error frame, any other id, a
short datagram) reaches python-can as before, so every count the bridge and
the modules keep of odd frames is unchanged.
"""
from __future__ import annotations

import socket

import can
from can.interfaces.udp_multicast.utils import pack_message

from powercube.udp_socket import bus_socket
from rigcommon import socket_filter
from rigcommon.socket_filter import ACCEPT, DROP, JEQ_K, JGE_K, JGT_K, LD_B_ABS, LD_H_ABS, LD_LEN, LD_W_ABS, RET_K

UDP_HEADER = 8                    # a UDP socket's filter sees the datagram from its UDP header
ID_TAGS = {0xCC: 1, 0xCD: 2}      # msgpack uint8 / uint16: the encodings of ids 128..65535


def _layout(arbitration_id: int) -> tuple[bytes, tuple[int, int], tuple[int, int], int]:
    """(packed template, timestamp value span, id value span, end of the
    is_error_frame value) for a standard data frame on `arbitration_id`."""
    msg = can.Message(arbitration_id=arbitration_id, is_extended_id=False, data=b"", timestamp=1.5)
    blob = pack_message(msg)
    ts_key, id_key, err_key = (b"\xa9timestamp", b"\xaearbitration_id", b"\xaeis_error_frame")
    ts = blob.index(ts_key) + len(ts_key)
    if blob[ts] != 0xCB:
        raise ValueError("python-can packs the timestamp as something other than a float64")
    id_at = blob.index(id_key) + len(id_key)
    width = ID_TAGS.get(blob[id_at])
    if width is None:
        raise ValueError(f"python-can packs id {arbitration_id:#x} in a way this filter does not read")
    end = blob.index(err_key) + len(err_key) + 1
    if not (ts + 9 <= id_at and blob.index(err_key) > id_at and blob[end - 1] == 0xC2):
        raise ValueError("python-can's frame layout is not timestamp, arbitration_id, ..., is_error_frame")
    return blob, (ts + 1, ts + 9), (id_at + 1, id_at + 1 + width), end


def _ranges(ids) -> list[tuple[int, int]]:
    out: list[list[int]] = []
    for i in sorted(set(ids)):
        if out and i == out[-1][1] + 1:
            out[-1][1] = i
        else:
            out.append([i, i])
    return [(a, b) for a, b in out]


def program(dropped_ids) -> list[tuple[int, int, int, int]]:
    """The filter as (code, jt, jf, k) instructions."""
    dropped = sorted(set(dropped_ids))
    if not dropped or dropped[0] < 128 or dropped[-1] > 0x7FF:
        raise ValueError("dropped ids must be standard ids of 128..0x7FF")
    code: list[list] = []            # [opcode, jt label/offset, jf label/offset, k]

    def emit(op, k=0, jt=0, jf=0):
        code.append([op, jt, jf, k])

    branches = []
    for tag in sorted({0xCC if i <= 0xFF else 0xCD for i in dropped}):
        blob, ts, ident, end = _layout(0xC1 if tag == 0xCC else 0x100)
        branches.append((tag, blob, ts, ident, end))
    tag_at = UDP_HEADER + branches[0][3][0] - 1
    emit(LD_B_ABS, tag_at)
    for n, (tag, *_rest) in enumerate(branches):
        emit(JEQ_K, tag, jt=("branch", n), jf=0)
    emit(RET_K, ACCEPT)
    for n, (tag, blob, ts, ident, end) in enumerate(branches):
        code.append(("label", ("branch", n)))
        emit(LD_LEN)
        emit(JGE_K, UDP_HEADER + end, jt=0, jf="accept")
        spans = [(0, ts[0]), (ts[1], ident[0]), (ident[1], end)]
        for lo, hi in spans:
            at = lo
            while at < hi:
                size = 4 if hi - at >= 4 else 2 if hi - at >= 2 else 1
                op = {4: LD_W_ABS, 2: LD_H_ABS, 1: LD_B_ABS}[size]
                emit(op, UDP_HEADER + at)
                emit(JEQ_K, int.from_bytes(blob[at:at + size], "big"), jt=0, jf="accept")
                at += size
        emit({1: LD_B_ABS, 2: LD_H_ABS}[ident[1] - ident[0]], UDP_HEADER + ident[0])
        for lo, hi in _ranges(dropped):
            emit(JGE_K, lo, jt=0, jf=("next", lo, n))
            emit(JGT_K, hi, jt=("next", lo, n), jf="drop")
            code.append(("label", ("next", lo, n)))
        emit(RET_K, ACCEPT)
    code.append(("label", "accept"))
    emit(RET_K, ACCEPT)
    code.append(("label", "drop"))
    emit(RET_K, DROP)

    where, out = {}, []
    for item in code:
        if item[0] == "label":
            where[item[1]] = len(out)
        else:
            out.append(item)
    for pc, ins in enumerate(out):
        for j in (1, 2):
            if not isinstance(ins[j], int):
                ins[j] = where[ins[j]] - pc - 1
                if not 0 <= ins[j] <= 255:
                    raise ValueError("filter program too long for classic BPF jumps")
    return [tuple(i) for i in out]


def attach(bus: can.BusABC, dropped_ids) -> bool:
    """Attach the filter to a udp_multicast bus's socket; False for any other
    interface (their drivers do not echo a socket's own frames)."""
    with bus_socket(bus) as sock:
        if sock is None:
            return False
        socket_filter.attach(sock, program(dropped_ids))
    return True
