"""Classic BPF socket filters (linux/filter.h): the opcodes the rig's filters use
and attaching a program to a socket (SO_ATTACH_FILTER). Programs are lists of
(code, jt, jf, k); the kernel runs them on each packet before it wakes anyone."""
from __future__ import annotations

import ctypes
import socket
import struct

SO_ATTACH_FILTER = getattr(socket, "SO_ATTACH_FILTER", 26)
LD_W_ABS, LD_H_ABS, LD_B_ABS, LD_LEN = 0x20, 0x28, 0x30, 0x80
JEQ_K, JGT_K, JGE_K = 0x15, 0x25, 0x35
RET_K = 0x06
ACCEPT, DROP = 0xFFFFFFFF, 0


def attach(sock: socket.socket, program: list[tuple[int, int, int, int]]) -> None:
    code = ctypes.create_string_buffer(b"".join(struct.pack("HBBI", *i) for i in program))
    sock.setsockopt(socket.SOL_SOCKET, SO_ATTACH_FILTER, struct.pack("HL", len(program), ctypes.addressof(code)))
