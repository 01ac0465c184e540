"""Socket-buffer checks of LCM subscribers."""
from __future__ import annotations

import re
import subprocess
from urllib.parse import parse_qs, urlparse


def requested_recv_buf(url: str) -> int | None:
    values = parse_qs(urlparse(url).query).get("recv_buf_size")
    return int(values[0]) if values else None


def socket_recv_buffers(pid: int) -> list[int]:
    """Kernel receive-buffer sizes (skmem rb) of the UDP sockets of a process."""
    out = subprocess.run(["ss", "-u", "-a", "-m", "-p", "-n"], capture_output=True, text=True).stdout
    sizes, mine = [], False
    for line in out.splitlines():
        if "users:" in line:
            mine = f"pid={pid}," in line
        match = re.search(r"skmem:\(r\d+,rb(\d+)", line)
        if match and mine:
            sizes.append(int(match.group(1)))
    return sizes
