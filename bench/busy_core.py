"""Keep one core busy for a bounded time: the "busy laptop" of the timing goals.

    with busy_core(seconds=600):     # a child Python busy loop at normal priority
        ...                          # measure

    with one_core_busy(seconds=60):  # the same, unless the machine is already that busy
        ...

The child ends by itself after `seconds` (so nothing outlives a crashed
benchmark) and is ended by PID when the block exits. Run directly,
`python bench/busy_core.py SECONDS` is the same loop in that process itself.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from contextlib import contextmanager

LOOP = "import sys, time\nend = time.monotonic() + float(sys.argv[1])\nwhile time.monotonic() < end:\n    pass\n"


@contextmanager
def busy_core(seconds: float = 900.0):
    child = subprocess.Popen([sys.executable, "-c", LOOP, str(seconds)])
    try:
        time.sleep(0.2)          # running before the measurement starts
        yield child.pid
    finally:
        if child.poll() is None:
            os.kill(child.pid, signal.SIGKILL)
        child.wait()


def busy_cores(seconds: float = 0.5) -> float:
    """How many CPUs' worth the machine spent outside idle and iowait over `seconds` (/proc/stat)."""
    def sample():
        with open("/proc/stat") as f:
            fields = [int(v) for v in f.readline().split()[1:]]
        return sum(fields[:8]), fields[3] + fields[4]     # user..steal; idle + iowait
    total0, idle0 = sample()
    time.sleep(seconds)
    total1, idle1 = sample()
    return (os.cpu_count() or 1) * (1.0 - (idle1 - idle0) / max(1, total1 - total0))


@contextmanager
def one_core_busy(seconds: float = 900.0, already: float = 0.7):
    """One core kept busy, counting what already runs: when the machine is busy by
    `already` CPUs or more (a caller's own busy loop, a "busy" CI rehearsal), no
    second loop is added. Two loops fill both vCPUs of this VM class, and then
    the host stops the whole VM for ~100 ms at a time (README, "Real-time").
    Yields the busy cores measured before and whether a loop was added."""
    before = busy_cores()
    if before >= already:
        yield before, False
        return
    with busy_core(seconds):
        yield before, True


if __name__ == "__main__":
    # The loop in this process itself: killing it by PID ends the load (a child
    # would outlive its parent, and a "busy" run would leave the machine busy).
    sys.argv[1:] = [sys.argv[1] if len(sys.argv) > 1 else "60"]
    exec(LOOP)
