"""Malformed LCM payloads, each one checked to be malformed.

Four kinds, in turn: random bytes; a valid message cut at a random length;
a valid message with one bit of its 8-byte fingerprint flipped; the valid
fingerprint followed by random bytes (reaches the type's decoder: lengths
and counts from the wire). A candidate that the rig's strict decoder
(rigcommon.lcm_decode: every read complete, no negative length, no bytes
left over; the C++ processes are at least as strict) accepts is not
malformed and is drawn again, so every payload sent must be counted as
undecodable by the process.
"""
from __future__ import annotations

import random
from collections import Counter

from rigcommon.lcm_decode import Undecodable, decode

KINDS = ("random bytes", "truncated", "wrong fingerprint", "corrupt body")


def is_malformed(cls, data: bytes) -> bool:
    try:
        decode(cls, data)
    except Undecodable:
        return True
    return False


def payloads(cls, valid: bytes, n: int, seed: int) -> tuple[list[bytes], Counter]:
    """n malformed payloads for type `cls` built around one valid encoding."""
    assert not is_malformed(cls, valid)
    rng = random.Random(seed)
    out: list[bytes] = []
    kinds: Counter[str] = Counter()
    while len(out) < n:
        kind = KINDS[len(out) % len(KINDS)]
        if kind == "random bytes":
            data = rng.randbytes(rng.randint(0, 2 * len(valid) + 16))
        elif kind == "truncated":
            data = valid[:rng.randrange(len(valid))]
        elif kind == "wrong fingerprint":
            fp = bytearray(valid[:8])
            fp[rng.randrange(8)] ^= 1 << rng.randrange(8)
            data = bytes(fp) + valid[8:]
        else:
            data = valid[:8] + rng.randbytes(rng.randint(0, len(valid)))
        if is_malformed(cls, data):
            out.append(data)
            kinds[kind] += 1
    return out, kinds


def describe(kinds: Counter) -> str:
    return ", ".join(f"{kinds[k]} {k}" for k in KINDS)
