"""Keep one core busy for a bounded time: the "busy laptop" of the timing goals.

    with busy_core(seconds=600):     # a child Python busy loop at normal priority
        ...                          # measure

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


if __name__ == "__main__":
    # The loop in this process itself: killing it by PID ends the load (a child
    # would outlive its parent, and a "busy" run would leave the machine busy).
    sys.argv[1:] = [sys.argv[1] if len(sys.argv) > 1 else "60"]
    exec(LOOP)
