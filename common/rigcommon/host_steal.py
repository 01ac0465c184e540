"""Time the host took from this machine's vCPUs: the steal column of /proc/stat.

On the VM class the rig is developed on, the host now and then holds one vCPU
for a whole 100 ms period (README, "Both cores saturated"). No priority inside
the guest survives that: the bridge goes silent and the emulated modules trip
their 60 ms watchdog, as real modules would. A run or a test that suffered one
is told so by a StealWatch instead of passing the host's stall off as the rig's
timing (or the rig's timing off as real time).
"""
from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass

TICK_S = 1.0 / os.sysconf("SC_CLK_TCK")
# A burst: at least 50 ms stolen from one vCPU, at least a quarter of the time
# since the last look. Measured on 2026-12-17: the background is 1.5-4 % steal in
# single ticks; the stalls that FAULT the bridge are 10 ticks (100 ms) at once.
BURST_S = 0.05
BURST_FRACTION = 0.25
POLL_S = 0.1


@dataclass(frozen=True)
class Burst:
    cpu: int
    stolen_s: float
    start: float          # wall clock (time.time()) of the look before, s
    end: float            # of the look that saw it, s

    def describe(self) -> str:
        seen = time.strftime("%H:%M:%S", time.localtime(self.end)) + f"{self.end % 1:.1f}"[1:]
        return f"the host took {1e3 * self.stolen_s:.0f} ms from vCPU {self.cpu} (seen at {seen})"


def read_steal(path: str = "/proc/stat") -> dict[int, float]:
    """Seconds stolen from each vCPU since boot."""
    stolen = {}
    with open(path) as f:
        for line in f:
            if line.startswith("cpu") and line[3].isdigit():
                fields = line.split()
                stolen[int(fields[0][3:])] = int(fields[8]) * TICK_S
    return stolen


class StealWatch:
    """Compares each look at the steal counters with the one before; a vCPU that
    lost BURST_S or more, and BURST_FRACTION or more of the interval, is a Burst."""

    def __init__(self, read=read_steal, clock=time.time):
        self.read, self.clock = read, clock
        self.last_time, self.last = clock(), read()
        self.bursts: list[Burst] = []
        self._lock = threading.Lock()          # a watcher thread and its owner both look

    def look(self) -> list[Burst]:
        with self._lock:
            now, stolen = self.clock(), self.read()
            interval = max(1e-6, now - self.last_time)
            new = [Burst(cpu, s - self.last.get(cpu, s), self.last_time, now) for cpu, s in stolen.items()
                   if s - self.last.get(cpu, s) >= max(BURST_S - 1e-9, BURST_FRACTION * interval)]
            self.last_time, self.last = now, stolen
            self.bursts += new
            return new

    def between(self, start: float, end: float) -> list[Burst]:
        """Bursts whose interval overlaps [start, end] (wall clock), after a last look."""
        self.look()
        with self._lock:
            return [b for b in self.bursts if b.end >= start and b.start <= end]


class StealWatchThread(threading.Thread):
    """A StealWatch looked at every POLL_S in a daemon thread; on_burst(burst) for each."""

    def __init__(self, on_burst=None, poll_s: float = POLL_S, watch: StealWatch | None = None):
        super().__init__(name="steal_watch", daemon=True)
        self.watch, self.on_burst, self.poll_s = watch or StealWatch(), on_burst, poll_s
        self._stopping = threading.Event()

    def run(self) -> None:
        while not self._stopping.wait(self.poll_s):
            for burst in self.watch.look():
                if self.on_burst is not None:
                    self.on_burst(burst)

    def stop(self) -> None:
        self._stopping.set()
        self.join(timeout=2 * self.poll_s + 1)
        self.watch.look()
