"""One rig per machine: `rig run` and `rig up` hold an exclusive lock while
their processes run.

The rig's real-time threads take most of a 2-core machine's real-time budget
(README, "Real-time priorities"); two rigs at once exceed it, and the kernel
then stops every FIFO thread for tens of milliseconds: module watchdogs trip
and runs FAULT for reasons that are not the rig's. A second launcher is
refused with the first one's pid, run folder and start time.

The lock is flock(2) on a file shared by every network namespace (they share
the filesystem), so it is released by the kernel when its holder exits,
killed or not: a stale lock cannot outlive a crashed launcher.
"""
from __future__ import annotations

import fcntl
import json
import os
import time
from pathlib import Path

from rigcommon.config import ConfigError

LOCK_PATH = Path(os.environ.get("RIG_MACHINE_LOCK", "/tmp/lcm-servo-rig.lock"))


class MachineLock:
    def __init__(self, path: Path = LOCK_PATH):
        self.path = path
        self.fd: int | None = None
        self.since = ""

    def acquire(self) -> None:
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _read_holder(fd)
            os.close(fd)
            raise ConfigError(
                f"another rig is running on this machine ({holder}; lock {self.path}). Two rigs at once "
                "overrun the real-time budget of the machine and both would fault; stop the other one first"
            ) from None
        self.fd = fd
        self.since = time.strftime("%Y-%m-%d %H:%M:%S")
        self._write_holder(run_dir=None)

    def note_run_dir(self, run_dir: Path) -> None:
        self._write_holder(run_dir=str(run_dir))

    def _write_holder(self, run_dir: str | None) -> None:
        os.ftruncate(self.fd, 0)
        os.pwrite(self.fd, json.dumps({"pid": os.getpid(), "run_dir": run_dir,
                                       "since": self.since}).encode(), 0)

    def release(self) -> None:
        if self.fd is not None:
            os.close(self.fd)          # closing the descriptor drops the flock
            self.fd = None


def _read_holder(fd: int) -> str:
    try:
        info = json.loads(os.pread(fd, 4096, 0).decode() or "{}")
        where = f", run folder {info['run_dir']}" if info.get("run_dir") else ""
        return f"pid {info['pid']}{where}, since {info['since']}"
    except (ValueError, KeyError):
        return "holder unknown"
