"""Datagrams the kernel dropped at UDP sockets of the test's network
namespace: a count lower than sent is then loss in transit, not a miscount.

A socket's `drops` (/proc/net/udp) also counts what a socket filter discarded
on purpose, so on the CAN bus, where powercube.echo_filter drops each side's
own ids, only the namespace's RcvbufErrors (/proc/net/snmp) is loss."""
from __future__ import annotations

import os
import re
from pathlib import Path

from powercube.udp_socket import bus_socket
from rigcommon import socket_filter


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


def receive_buffer_errors() -> int:
    """Datagrams dropped for a full receive buffer, at any UDP socket of this
    network namespace (/proc/net/snmp, Udp RcvbufErrors); a socket filter's
    discards are not among them."""
    rows = [line.split() for line in Path("/proc/net/snmp").read_text().splitlines() if line.startswith("Udp:")]
    return int(rows[1][rows[0].index("RcvbufErrors")])


def deaf(bus) -> None:
    """A udp_multicast bus that only sends: a filter discards whatever reaches its
    socket, whose unread queue would otherwise overflow into receive_buffer_errors()."""
    with bus_socket(bus) as sock:
        if sock is not None:
            socket_filter.attach(sock, [(socket_filter.RET_K, 0, 0, socket_filter.DROP)])
