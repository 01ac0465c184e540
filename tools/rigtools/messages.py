"""Decoding any rig message by its LCM fingerprint, and per-channel sequence
accounting (loss shows up as gaps in `seq`)."""
from __future__ import annotations

import re
from dataclasses import dataclass, field

import rig

TYPES = {getattr(rig, name)._get_packed_fingerprint(): getattr(rig, name)
         for name in dir(rig) if name.endswith("_t")}


def message_type(data: bytes):
    """The rig type class of an encoded message, or None."""
    return TYPES.get(bytes(data[:8]))


def decode(data: bytes):
    """The decoded message, or None when the fingerprint is unknown or the payload is bad."""
    cls = message_type(data)
    if cls is None:
        return None
    try:
        return cls.decode(data)
    except Exception:  # truncated or corrupt payload
        return None


def bridge_fault(status) -> tuple[bool, str | None]:
    """A decoded PROCESS_STATUS: (whether arm_bridge sent it, its FAULT message or None).
    arm_bridge's status message starts with "FAULT" for as long as it is faulted."""
    if status.name != "arm_bridge":
        return False, None
    return True, status.message if status.message.startswith("FAULT") else None


@dataclass
class SequenceCounter:
    """Counts messages, gaps (lost seq numbers) and out-of-order/duplicate seqs of one stream."""
    count: int = 0
    lost: int = 0
    reordered: int = 0
    last: int | None = None

    def add(self, seq: int) -> None:
        self.count += 1
        if self.last is not None:
            if seq > self.last + 1:
                self.lost += seq - self.last - 1
            elif seq <= self.last:
                self.reordered += 1
                return
        self.last = seq


@dataclass
class ChannelStats:
    channels: dict[str, SequenceCounter] = field(default_factory=dict)
    undecodable: dict[str, int] = field(default_factory=dict)

    def add(self, channel: str, data: bytes) -> None:
        msg = decode(data)
        if msg is None:
            self.undecodable[channel] = self.undecodable.get(channel, 0) + 1
            return
        counter = self.channels.setdefault(self._stream(channel, msg), SequenceCounter())
        seq = getattr(msg, "seq", None)
        if seq is None:
            counter.count += 1
        else:
            counter.add(int(seq))

    @staticmethod
    def _stream(channel: str, msg) -> str:
        # Every process publishes its own PROCESS_STATUS sequence on one channel.
        if isinstance(msg, rig.process_status_t):
            return f"{channel}/{msg.name}"
        return channel

    def lost(self) -> dict[str, int]:
        return {name: c.lost for name, c in sorted(self.channels.items())}


def read_log(path, channel_regex: str | None = None):
    """Yields the events (eventnum, timestamp, channel, data) of a plain or
    zstd-compressed log (logs/logfile.py; `X.lcmlog` finds `X.lcmlog.zst`, a run
    folder its log), optionally only channels matching a regex."""
    from .logs.logfile import iter_events

    pattern = re.compile(channel_regex) if channel_regex else None
    for event in iter_events(path):
        if pattern is None or pattern.fullmatch(event.channel):
            yield event


def log_stats(path, channel_regex: str | None = None) -> ChannelStats:
    stats = ChannelStats()
    for event in read_log(path, channel_regex):
        stats.add(event.channel, event.data)
    return stats
