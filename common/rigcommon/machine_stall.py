"""Times the machine itself stopped the rig: a vCPU taken by the host (the
steal column of /proc/stat), or every real-time thread on a vCPU held by the
kernel (a SCHED_FIFO 99 probe that wakes late without steal: the kernel's
real-time budget, on 6.12+ kernels its fair server, giving starved normal
tasks their 50 ms of each second), or a slow spell: the probe woke late again
and again, losing SLOW_LOST_S of SLOW_SPAN_S without steal.

On the VM class the rig is developed on, the host now and then holds one vCPU
for a whole 100 ms period, and when the rig's real-time threads fill a vCPU
(a busy or slow host) the kernel stops them all for 50 ms (README, "Both cores
saturated"). No priority inside the guest survives either: the bridge goes
silent and the emulated modules trip their 60 ms watchdog, as real modules
would. A run or a test that suffered one is told so by a StallWatch instead of
passing the machine's stall off as the rig's timing (or the rig's timing off
as real time).
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass

from . import realtime
from .parent_death import die_with_parent

TICK_S = 1.0 / os.sysconf("SC_CLK_TCK")
# A stall: at least 50 ms stolen from one vCPU, at least a quarter of the time
# since the last look. Measured on 2026-12-17: the background is 1.5-4 % steal in
# single ticks; the stalls that FAULT the bridge are 10 ticks (100 ms) at once.
STOLEN_S = 0.05
STOLEN_FRACTION = 0.25
POLL_S = 0.1
# The probe: a FIFO 99 process pinned to each vCPU, sleeping PROBE_SLEEP_S. Its late
# wake-ups in the 2026-12-17 rehearsals (a 1 ms sleep, logging those over 20 ms):
# 100-103 ms with as much steal (the host's), 49-54 ms with none (the kernel's hold:
# 50 ms of its 1 s real-time period), and a few a minute of 20-40 ms with none. A
# wake-up later than PROBE_GAP_S with less than half of it stolen is the kernel's.
PROBE_SLEEP_S = 0.002
PROBE_GAP_S = 0.03
# A slow spell: no single wake-up that late, but wake-ups each more than SLOW_WAKE_S late
# adding up to SLOW_LOST_S within SLOW_SPAN_S. Measured on 2026-12-25 (kernel 7.3, booted
# preempt=none) with a FIFO 99 probe per vCPU, 1 ms sleeps, beside `make run`: in each run
# one spell of ~100 ms in which both probes woke 3-8 ms late every time, 42-57 ms lost per
# 100 ms with at most one tick of steal, exactly while verify_can found 49-184 emulated-module
# replies later than the 8 ms ack window (up to 62 ms). Outside the spells no 100 ms lost
# more than 27 ms; inside them woken real-time threads waited up to 24 ms on an idle vCPU.
SLOW_WAKE_S = 0.001
SLOW_SPAN_S = 0.1
SLOW_LOST_S = 0.03
STOLEN, HELD = "stolen", "held"


@dataclass(frozen=True)
class Stall:
    cpu: int
    seconds: float
    start: float          # wall clock (time.time()) of the look before, s
    end: float            # of the look that saw it, s
    kind: str = STOLEN    # STOLEN: by the host; HELD: the kernel held every real-time thread

    def describe(self) -> str:
        seen = time.strftime("%H:%M:%S", time.localtime(self.end)) + f"{self.end % 1:.1f}"[1:]
        if self.kind == HELD and self.end - self.start > 1.5 * self.seconds:
            return (f"vCPU {self.cpu} ran its highest real-time thread late, {1e3 * self.seconds:.0f} ms lost in "
                    f"{1e3 * (self.end - self.start):.0f} ms (not stolen: a slow spell; seen at {seen})")
        if self.kind == HELD:
            return (f"the kernel held every real-time thread on vCPU {self.cpu} for {1e3 * self.seconds:.0f} ms "
                    f"(not stolen: its real-time budget; seen at {seen})")
        return f"the host took {1e3 * self.seconds:.0f} ms from vCPU {self.cpu} (seen at {seen})"


def read_steal(path: str = "/proc/stat") -> dict[int, float]:
    """Seconds stolen from each vCPU since boot."""
    stolen = {}
    with open(path) as f:
        for line in f:
            if line.startswith("cpu") and line[3].isdigit():
                fields = line.split()
                stolen[int(fields[0][3:])] = int(fields[8]) * TICK_S
    return stolen


class StallWatch:
    """Compares each look at the steal counters with the one before; a vCPU that
    lost STOLEN_S or more, and STOLEN_FRACTION or more of the interval, is a Stall.
    The probes' HELD stalls are added by `add`."""

    def __init__(self, read=read_steal, clock=time.time):
        self.read, self.clock = read, clock
        self.last_time, self.last = clock(), read()
        self.stalls: list[Stall] = []
        self._lock = threading.Lock()          # a watcher thread and its owner both look

    def look(self) -> list[Stall]:
        with self._lock:
            now, stolen = self.clock(), self.read()
            interval = max(1e-6, now - self.last_time)
            new = [Stall(cpu, s - self.last.get(cpu, s), self.last_time, now) for cpu, s in stolen.items()
                   if s - self.last.get(cpu, s) >= max(STOLEN_S - 1e-9, STOLEN_FRACTION * interval)]
            self.last_time, self.last = now, stolen
            self.stalls += new
            return new

    def add(self, stall: Stall) -> None:
        with self._lock:
            self.stalls.append(stall)

    def between(self, start: float, end: float) -> list[Stall]:
        """Stalls whose interval overlaps [start, end] (wall clock), after a last look."""
        self.look()
        with self._lock:
            return [s for s in self.stalls if s.end >= start and s.start <= end]


def held_stall(line: str) -> Stall | None:
    """A probe's report `cpu end_wall gap_s stolen_s [span_s]` as a HELD stall, or
    None when the host's steal explains at least half of the gap (the steal look
    reports that one). span_s: a slow spell's length (gap_s is then the time lost in it)."""
    cpu, end, gap, stolen, *span = line.split()
    gap_s, stolen_s = float(gap), float(stolen)
    if stolen_s >= gap_s / 2:
        return None
    return Stall(int(cpu), gap_s, float(end) - (float(span[0]) if span else gap_s), float(end), HELD)


class SlowSpell:
    """Adds up the probe's late wake-ups: `wake(now, gap)` returns (lost_s, span_s)
    once the wake-ups later than SLOW_WAKE_S within the last SLOW_SPAN_S have lost
    SLOW_LOST_S, and starts counting afresh."""

    def __init__(self, sleep_s: float = PROBE_SLEEP_S):
        self.sleep_s = sleep_s
        self.late: list[tuple[float, float]] = []        # (wake time, how late)

    def wake(self, now: float, gap: float) -> tuple[float, float] | None:
        late = gap - self.sleep_s
        if late <= SLOW_WAKE_S:
            return None
        self.late = [(t, s) for t, s in self.late if now - t < SLOW_SPAN_S] + [(now, late)]
        lost = sum(s for _, s in self.late)
        if lost < SLOW_LOST_S:
            return None
        span = now - self.late[0][0] + self.late[0][1] + self.sleep_s
        self.late = []
        return lost, span


def probe(cpu: int, parent: int) -> None:
    """One vCPU's probe (python -m rigcommon.machine_stall CPU PARENT_PID): pinned, FIFO 99,
    sleeps PROBE_SLEEP_S and prints each wake-up later than PROBE_GAP_S with the
    vCPU's steal over it; its parent kills it, and its parent's death does too
    (a FIFO 99 orphan would outlive a launcher killed by SIGKILL)."""
    die_with_parent(signal.SIGKILL)
    if os.getppid() != parent:                                       # the parent died before that
        return
    os.sched_setaffinity(0, {cpu})
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(99))
    except PermissionError:        # below FIFO 99 a late wake-up proves nothing: no probe
        return
    last, stolen = time.monotonic(), read_steal()[cpu]
    spell = SlowSpell()
    n = 0
    while True:
        time.sleep(PROBE_SLEEP_S)
        now = time.monotonic()
        n += 1
        gap = now - last
        slow = None if gap > PROBE_GAP_S else spell.wake(now, gap)
        if gap > PROBE_GAP_S or slow is not None:
            then = read_steal()[cpu]
            lost, span = (gap, "") if slow is None else (slow[0], f" {slow[1]:.4f}")
            print(f"{cpu} {time.time():.4f} {lost:.4f} {then - stolen:.3f}{span}", flush=True)
            stolen = then
        elif n % 100 == 0:                       # every ~0.2 s: the steal a gap is measured against
            stolen = read_steal()[cpu]
        last = now


class StallWatchThread(threading.Thread):
    """A StallWatch looked at every POLL_S in a daemon thread, and (where SCHED_FIFO
    99 is allowed) a probe process per vCPU; on_stall(stall) for each stall."""

    def __init__(self, on_stall=None, poll_s: float = POLL_S, watch: StallWatch | None = None,
                 probes: bool | None = None):
        """probes: None asks whether SCHED_FIFO is available (realtime.available)."""
        super().__init__(name="stall_watch", daemon=True)
        self.watch, self.on_stall, self.poll_s = watch or StallWatch(), on_stall, poll_s
        self._stopping = threading.Event()
        self.probes: list[subprocess.Popen] = []
        self.want_probes = realtime.available()[0] if probes is None else probes

    def start(self) -> None:
        if self.want_probes:
            for cpu in sorted(os.sched_getaffinity(0)):
                p = subprocess.Popen([sys.executable, "-m", "rigcommon.machine_stall", str(cpu), str(os.getpid())],
                                     stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
                self.probes.append(p)
                threading.Thread(target=self._read_probe, args=(p,), name=f"stall_probe_{cpu}", daemon=True).start()
        super().start()

    def _read_probe(self, p: subprocess.Popen) -> None:
        for line in p.stdout:
            stall = held_stall(line)
            if stall is not None:
                self.watch.add(stall)
                if self.on_stall is not None:
                    self.on_stall(stall)

    def run(self) -> None:
        while not self._stopping.wait(self.poll_s):
            for stall in self.watch.look():
                if self.on_stall is not None:
                    self.on_stall(stall)

    def stop(self) -> None:
        self._stopping.set()
        for p in self.probes:
            p.kill()
            p.wait()
        if self.is_alive():
            self.join(timeout=2 * self.poll_s + 1)
        self.watch.look()


if __name__ == "__main__":
    probe(int(sys.argv[1]), int(sys.argv[2]))
