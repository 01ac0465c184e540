"""Locating LCM's own programs in the wheel, and socket-buffer checks."""
from __future__ import annotations

import re
import subprocess
import sysconfig
from pathlib import Path
from urllib.parse import parse_qs, urlparse

WHEEL_ROOT = Path(sysconfig.get_paths()["purelib"])


def lcm_program(name: str) -> Path:
    """The real binary (site-packages/bin), not the venv's Python wrapper, which
    ignores SIGINT in the background and orphans the program on SIGTERM."""
    path = WHEEL_ROOT / "bin" / name
    if not path.exists():
        raise FileNotFoundError(f"{path}: not found; is the lcm wheel installed (make setup)?")
    return path


def lcm_jar() -> Path:
    return WHEEL_ROOT / "share" / "java" / "lcm.jar"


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
