"""Decoding LCM messages from the network without trusting them.

lcm-gen's Python `decode` raises ValueError for a wrong fingerprint but
struct.error, IndexError or others for a payload that is cut short or
carries nonsense lengths, and it ignores bytes left over at the end. A
process must count such a message and go on, never die of it.
"""
from __future__ import annotations

import struct
from io import BytesIO

# What lcm-gen's generated decoders raise on bad input.
_DECODE_ERRORS = (ValueError, IndexError, struct.error, OverflowError, MemoryError, EOFError)


class Undecodable(ValueError):
    """The payload is not a valid encoding of the expected type."""


class _Exact(BytesIO):
    """A buffer whose every read must be complete: lcm-gen reads a string with
    `read(length)` and would accept a shorter one at the end of a payload."""

    def read(self, n=-1):
        if n is None or n < 0:   # a negative length from the wire would mean "the rest"
            raise EOFError(f"negative length {n}")
        data = super().read(n)
        if len(data) != n:
            raise EOFError(f"ends {n - len(data)} bytes short")
        return data


def decode(cls, data: bytes):
    """`cls.decode(data)` that raises only Undecodable, also for trailing bytes."""
    buf = _Exact(data)
    try:
        msg = cls.decode(buf)
    except _DECODE_ERRORS as exc:
        raise Undecodable(f"{cls.__name__}: {len(data)} bytes: {exc or type(exc).__name__}") from None
    if buf.tell() != len(data):
        raise Undecodable(f"{cls.__name__}: {len(data) - buf.tell()} bytes after the message")
    return msg
