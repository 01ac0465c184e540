"""Socket-buffer checks of LCM subscribers."""
from __future__ import annotations

import re
import subprocess
from urllib.parse import parse_qs, urlparse


def requested_recv_buf(url: str) -> int | None:
    values = parse_qs(urlparse(url).query).get("recv_buf_size")
    return int(values[0]) if values else None


def udp_socket_memory(pid: int) -> list[dict[str, int]]:
    """The kernel's skmem counters (`ss -m`) of each UDP socket of a process:
    rb is its receive buffer, d the datagrams the kernel dropped at it (buffer
    full, or refused by a socket filter)."""
    out = subprocess.run(["ss", "-u", "-a", "-m", "-p", "-n"], capture_output=True, text=True).stdout
    sockets, mine = [], False
    for line in out.splitlines():
        if "users:" in line:
            mine = f"pid={pid}," in line
        match = re.search(r"skmem:\(([^)]*)\)", line)
        if match and mine:
            fields = (re.fullmatch(r"([a-z_]+)(\d+)", f) for f in match.group(1).split(","))
            sockets.append({m.group(1): int(m.group(2)) for m in fields if m})
    return sockets


def socket_recv_buffers(pid: int) -> list[int]:
    """Kernel receive-buffer sizes (skmem rb) of the UDP sockets of a process."""
    return [s["rb"] for s in udp_socket_memory(pid) if "rb" in s]
