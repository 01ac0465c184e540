"""Loopback UDP round trips between two SCHED_FIFO threads (the bridge ⇄
emulated-module path: FIFO 80 ⇄ 83) under the loads a lab laptop sees:
nothing, one core busy (bench/busy_core.py), both cores busy (on this
VM class the host then freezes the whole VM for ~100 ms at a time), buffered writes (dd, 1.5 GB a
pass) with a `sync` after each, the same writes with O_DIRECT, and without
the sync — what a build's object files or a pip install put on the disk.

    tools/isolate .venv/bin/python bench/probe_loopback_latency.py [--seconds 8]

Needs root (SCHED_FIFO). Each load is a child process ended by PID; the
probe's numbers are measured by the probe itself (it is the user of the path).
"""
from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
# dd (coreutils) writes as fast as a build's linker or an unpacking pip does: 1.5 GB per pass.
WRITE_LOOP = """
end=$((SECONDS+$2))
while [ $SECONDS -lt $end ]; do dd if=/dev/zero of="$1" bs=1M count=1500 $3 status=none; $4; done
rm -f "$1"
"""


def round_trips(seconds: float) -> list[float]:
    a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    a.bind(("127.0.0.1", 0))
    b.bind(("127.0.0.1", 0))
    a.settimeout(2.0)

    def echo():
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(83))
        while True:
            data, addr = b.recvfrom(64)
            if data == b"q":
                return
            b.sendto(data, addr)

    thread = threading.Thread(target=echo)
    thread.start()
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(80))
    out, end = [], time.monotonic() + seconds
    try:
        while time.monotonic() < end:
            t0 = time.monotonic()
            a.sendto(b"x", b.getsockname())
            a.recvfrom(64)
            out.append(time.monotonic() - t0)
            time.sleep(0.001)
    finally:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        a.sendto(b"q", b.getsockname())
        thread.join()
    return out


def load(kind: str, seconds: float, scratch: Path) -> subprocess.Popen | None:
    if kind == "idle":
        return None
    if kind in ("one core busy", "two cores busy"):
        loops = "; ".join([f"{sys.executable!r} {str(HERE / 'busy_core.py')!r} {seconds}"] * (1 if kind == "one core busy" else 2))
        return subprocess.Popen(["bash", "-c", loops.replace("; ", " & ") + " & wait"], start_new_session=True)
    flags, after = {"buffered writes + sync": ("", "sync"), "O_DIRECT writes": ("oflag=direct", "true"),
                     "buffered writes, no sync": ("", "true")}[kind]
    return subprocess.Popen(["bash", "-c", WRITE_LOOP, "load", str(scratch / "load.bin"), str(int(seconds)), flags, after],
                            start_new_session=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=8.0)
    a = ap.parse_args()
    print("| load | round trips | p50 ms | p99 ms | p99.9 ms | max ms |\n|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory(dir=Path.home()) as scratch:
        for kind in ("idle", "one core busy", "two cores busy", "buffered writes + sync", "O_DIRECT writes",
                     "buffered writes, no sync"):
            child = load(kind, a.seconds + 2, Path(scratch))
            try:
                time.sleep(1.0 if child else 0)
                rt = sorted(round_trips(a.seconds))
            finally:
                if child is not None and child.poll() is None:
                    os.killpg(child.pid, signal.SIGKILL)     # its own session: the load and its children
                if child is not None:
                    child.wait()
            n = len(rt)
            q = lambda f: 1e3 * rt[min(n - 1, int(f * n))]
            print(f"| {kind} | {n} | {q(0.5):.2f} | {q(0.99):.2f} | {q(0.999):.2f} | {1e3 * rt[-1]:.1f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
