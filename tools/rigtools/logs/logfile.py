"""LCM event logs on disk, plain or zstd-compressed, read the same way.

A compressed log (`*.lcmlog.zst`, what `rig log` writes by default) is the
byte stream of a plain LCM event log in one standard zstd frame: `zstd -d`
or `rig decompress` gives back the plain log that `lcm-logplayer` and
`lcm.EventLog` read, byte for byte. `iter_events` reads either kind (told
apart by the file's first bytes, not its name) and a compressed log cut
short by a killed logger up to its last complete event.

The record format (liblcm's eventlog.c): sync word 0xEDA1DA01, event number,
timestamp (µs), channel length, data length — big-endian — then the channel
name and the data.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

import lcm
import zstandard

SYNC = 0xEDA1DA01
HEADER = struct.Struct(">IqqII")
ZSTD_MAGIC = b"\x28\xb5\x2f\xfd"
SUFFIX = ".zst"
CHUNK = 1 << 17            # compressed bytes per read: ~130 kB, up to ~20 MB of log (bounded memory)
DEFAULT_LEVEL = 3


@dataclass(slots=True)
class Event:
    """What lcm.EventLog yields: eventnum, timestamp (µs), channel, data."""
    eventnum: int
    timestamp: int
    channel: str
    data: bytes


class LogFormatError(ValueError):
    pass


def is_compressed(path) -> bool:
    with open(path, "rb") as f:
        return f.read(4) == ZSTD_MAGIC


def resolve_log(path) -> Path:
    """The log a user or a caller means: the file itself; `X.lcmlog` when only
    `X.lcmlog.zst` exists (and the other way round); in a run folder its
    `rig.lcmlog[.zst]`, else its only log."""
    path = Path(path)
    if path.is_dir():
        for name in ("rig.lcmlog.zst", "rig.lcmlog"):
            if (path / name).is_file():
                return path / name
        logs = sorted(p for p in path.iterdir() if p.name.endswith((".lcmlog", ".lcmlog.zst")))
        if not logs:
            raise FileNotFoundError(f"{path}: no .lcmlog or .lcmlog.zst in this folder")
        return logs[0]
    if path.exists():
        return path
    other = path.with_name(path.name[:-len(SUFFIX)]) if path.name.endswith(SUFFIX) \
        else path.with_name(path.name + SUFFIX)
    if other.exists():
        return other
    raise FileNotFoundError(f"{path}: no such log")


def sidecar(log) -> Path:
    """The metadata file `rig log` writes beside a log: `rig.lcmlog.json` for
    both `rig.lcmlog` and `rig.lcmlog.zst`."""
    log = Path(log)
    name = log.name[:-len(SUFFIX)] if log.name.endswith(SUFFIX) else log.name
    return log.with_name(name + ".json")


def iter_events(path):
    """Every event of a plain or compressed log, in order."""
    path = resolve_log(path)
    if not is_compressed(path):
        log = lcm.EventLog(str(path), "r")
        try:
            yield from log
        finally:
            log.close()
        return
    with open(path, "rb") as f:
        yield from _parse(_decompressed_chunks(f), path)


def _decompressed_chunks(f):
    dctx = zstandard.ZstdDecompressor()
    dobj = dctx.decompressobj()
    while chunk := f.read(CHUNK):
        while chunk:
            out = dobj.decompress(chunk)
            if out:
                yield out
            if dobj.eof:                      # a next frame (concatenated logs) starts here
                chunk = dobj.unused_data
                dobj = dctx.decompressobj()
            else:
                chunk = b""
    # An unfinished last frame (logger killed) ends here: what it held is yielded.


def _parse(chunks, path):
    buf = bytearray()
    for chunk in chunks:
        buf += chunk
        pos, size = 0, len(buf)
        with memoryview(buf) as view:           # one copy per event's data, not two
            while size - pos >= HEADER.size:
                sync, num, stamp, clen, dlen = HEADER.unpack_from(buf, pos)
                if sync != SYNC:
                    raise LogFormatError(f"{path}: not an LCM event log (bad sync word at byte {pos})")
                start = pos + HEADER.size
                end = start + clen + dlen
                if end > size:
                    break
                yield Event(num, stamp, str(view[start:start + clen], "utf-8"), bytes(view[start + clen:end]))
                pos = end
        del buf[:pos]
    # A partial record at the end (a log cut short) is dropped, as liblcm does.


def record(event) -> bytes:
    """An event as the bytes of its LCM log record."""
    channel = event.channel.encode()
    return HEADER.pack(SYNC, event.eventnum, event.timestamp, len(channel), len(event.data)) + channel + event.data


def decompress(src, dst) -> int:
    """Writes the plain LCM log of a compressed (or plain) log; returns the
    number of events. Only complete events are written."""
    n = 0
    with open(dst, "wb") as out:
        for event in iter_events(src):
            out.write(record(event))
            n += 1
    return n


def compress(src, dst, level: int = DEFAULT_LEVEL, threads: int = 1) -> int:
    """Writes the zstd-compressed log of a plain (or compressed) log; returns
    the number of events."""
    n = 0
    cctx = zstandard.ZstdCompressor(level=level, write_checksum=True, threads=threads)
    with open(dst, "wb") as raw, cctx.stream_writer(raw, closefd=False) as out:
        for event in iter_events(src):
            out.write(record(event))
            n += 1
    return n
