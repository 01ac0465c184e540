"""PROCESS_STATUS heartbeats, the same for every Python process."""
from __future__ import annotations

import gc
import os
import time

import rig

from .config import channel


class Heartbeat:
    """Counters of one process, published on PROCESS_STATUS at most every `period` s."""

    def __init__(self, lc, name: str, period: float = 1.0):
        self.lc, self.name, self.period = lc, name, period
        self.state = rig.process_status_t.STARTING
        self.message = ""
        self.rx = self.tx = self.dropped = self.errors = 0
        self.counters: dict[str, int] = {}
        self.metrics: dict[str, float] = {}
        self._seq = 0
        self._last = 0.0
        self._channel = channel("process_status")
        self._gc = GcPauses(lambda: self.state == rig.process_status_t.RUNNING)

    def count(self, name: str, n: int = 1) -> None:
        self.counters[name] = self.counters.get(name, 0) + n

    def poll(self, now: float | None = None) -> bool:
        """Publish if a period has passed; returns whether it did."""
        now = time.monotonic() if now is None else now
        if now - self._last < self.period:
            return False
        self._last = now
        self.publish()
        return True

    def publish(self) -> None:
        msg = rig.process_status_t()
        msg.utime = int(time.time() * 1e6)
        msg.seq = self._seq
        self._seq += 1
        msg.name, msg.pid, msg.state, msg.message = self.name, os.getpid(), self.state, self.message
        msg.rx, msg.tx, msg.dropped, msg.errors = self.rx, self.tx, self.dropped, self.errors
        self.counters["gc_collections"], self.metrics["gc_pause_max_ms"] = self._gc.count, self._gc.max_ms
        msg.n_counters = len(self.counters)
        msg.counter_name = list(self.counters)
        msg.counter_value = [int(v) for v in self.counters.values()]
        msg.n_metrics = len(self.metrics)
        msg.metric_name = list(self.metrics)
        msg.metric_value = [float(v) for v in self.metrics.values()]
        self.lc.publish(self._channel, msg.encode())


class GcPauses:
    """Python's garbage collector stops every thread of the process while it runs
    (it holds the GIL), the real-time ones included: its collections and the
    longest pause, for PROCESS_STATUS (`gc_collections`, `gc_pause_max_ms`).
    Only collections while `counting()` (the process RUNNING): the deliberate
    full collection before `gc.freeze()` at the end of start-up stalls no cycle."""

    def __init__(self, counting=lambda: True):
        self.count = 0
        self.max_ms = 0.0
        self._start = 0.0
        self._counting = counting
        gc.callbacks.append(self._on_gc)

    def _on_gc(self, phase: str, _info: dict) -> None:
        if phase == "start":
            self._start = time.perf_counter()
        elif self._counting():
            self.count += 1
            self.max_ms = max(self.max_ms, 1e3 * (time.perf_counter() - self._start))
