"""Datagrams the kernel dropped at a process's UDP sockets (its receive
buffer was full), from /proc/net/udp of the test's network namespace: a
count lower than sent is then loss in transit, not a miscount."""
from __future__ import annotations

import os
import re
from pathlib import Path


def _inodes(pid: int) -> set[int]:
    out = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            m = re.fullmatch(r"socket:\[(\d+)\]", os.readlink(fd))
        except OSError:
            continue
        if m:
            out.add(int(m.group(1)))
    return out


def drops(pid: int, port: int) -> int:
    """Sum of the `drops` column over `pid`'s UDP sockets bound to `port`."""
    inodes = _inodes(pid)
    total = 0
    for line in Path("/proc/net/udp").read_text().splitlines()[1:]:
        f = line.split()
        local_port = int(f[1].split(":")[1], 16)
        if local_port == port and int(f[9]) in inodes:
            total += int(f[12])
    return total
