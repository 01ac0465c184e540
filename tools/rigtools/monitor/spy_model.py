"""What `rig spy` shows, without I/O: per-channel counts, rate, interval
jitter, bandwidth, sequence gaps, staleness and the latest decoded message."""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

from ..messages import SequenceCounter, decode

WINDOW_S = 2.0


@dataclass
class ChannelView:
    name: str
    count: int = 0
    undecodable: int = 0
    seq: SequenceCounter = field(default_factory=SequenceCounter)
    arrivals: deque = field(default_factory=deque)      # (time, bytes) within the window
    last_time: float | None = None
    last_message: object = None
    type_name: str = "?"

    def add(self, data: bytes, now: float) -> None:
        self.count += 1
        self.arrivals.append((now, len(data)))
        self.last_time = now
        msg = decode(data)
        if msg is None:
            self.undecodable += 1
            return
        self.last_message = msg
        self.type_name = type(msg).__name__
        if hasattr(msg, "seq") and not self.name.startswith("PROCESS_STATUS"):
            self.seq.add(int(msg.seq))

    def trim(self, now: float) -> None:
        while self.arrivals and now - self.arrivals[0][0] > WINDOW_S:
            self.arrivals.popleft()

    def row(self, now: float) -> dict:
        self.trim(now)
        times = [t for t, _ in self.arrivals]
        intervals = [b - a for a, b in zip(times, times[1:])]
        span = (times[-1] - times[0]) if len(times) > 1 else 0.0
        rate = (len(times) - 1) / span if span > 0 else 0.0
        mean = sum(intervals) / len(intervals) if intervals else None
        age = now - self.last_time if self.last_time is not None else None
        stale = age is not None and age > max(1.0, 3 * mean if mean else 1.0)
        return {"channel": self.name, "type": self.type_name, "count": self.count, "hz": rate,
                "min_ms": 1e3 * min(intervals) if intervals else None,
                "max_ms": 1e3 * max(intervals) if intervals else None,
                "kbps": sum(n for _, n in self.arrivals) / WINDOW_S / 1e3 * 8,
                "lost": self.seq.lost, "undecodable": self.undecodable, "stale": stale,
                "age_s": age}


class SpyModel:
    def __init__(self):
        self.channels: dict[str, ChannelView] = {}

    def add(self, channel: str, data: bytes, now: float) -> None:
        view = self.channels.get(channel)
        if view is None:
            view = self.channels[channel] = ChannelView(channel)
        view.add(data, now)

    def rows(self, now: float) -> list[dict]:
        return [self.channels[name].row(now) for name in sorted(self.channels)]


def message_fields(msg, max_items: int = 8) -> list[tuple[str, str]]:
    """(name, value) lines of a decoded LCM message, long arrays shortened."""
    out = []
    for name in getattr(msg, "__slots__", []):
        value = getattr(msg, name)
        if isinstance(value, (bytes, bytearray)):
            text = f"<{len(value)} bytes>"
        elif isinstance(value, (list, tuple)):
            items = [fmt(v) for v in value[:max_items]]
            text = "[" + ", ".join(items) + (f", … ({len(value)})" if len(value) > max_items else "") + "]"
        else:
            text = fmt(value)
        out.append((name, text))
    return out


def fmt(value) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(fmt(v) for v in value) + "]"
    if isinstance(value, (bytes, bytearray)):
        return f"<{len(value)} bytes>"
    return str(value)


def format_table(rows: list[dict]) -> list[str]:
    head = f"{'channel':<20} {'type':<20} {'count':>8} {'Hz':>8} {'min ms':>8} {'max ms':>8} {'kbit/s':>9} {'lost':>6} {'bad':>5}"
    lines = [head]
    for r in rows:
        mn = f"{r['min_ms']:.2f}" if r["min_ms"] is not None else "-"
        mx = f"{r['max_ms']:.2f}" if r["max_ms"] is not None else "-"
        lines.append(f"{r['channel'][:20]:<20} {r['type'][:20]:<20} {r['count']:>8} {r['hz']:>8.1f} {mn:>8} "
                     f"{mx:>8} {r['kbps']:>9.1f} {r['lost']:>6} {r['undecodable']:>5}"
                     + ("  STALE" if r["stale"] else ""))
    return lines
