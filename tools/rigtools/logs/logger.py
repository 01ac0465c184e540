"""rig log: record every channel (or a regex) to an LCM event log
(build/tools/logger/rig_logger, see its header for why not lcm-logger), write
a metadata sidecar, and count sequence gaps per channel when it stops.

The log is zstd-compressed (`*.lcmlog.zst`, logfile.py) unless `--raw` or an
`-o` name without `.zst` asks for a plain one: the file name always says
which it is, so `lcm-logplayer` is never handed a compressed file."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

import lcm

import rig
from rigcommon import realtime
from rigcommon.config import REPO_ROOT, RIG_NAMES, config_hash, lcm_url
from rigcommon.heartbeat import Heartbeat
from rigcommon.netns import require_isolated
from rigcommon.parent_death import die_with_parent

from .recv_buffer import requested_recv_buf, socket_recv_buffers, udp_socket_memory
from .logfile import DEFAULT_LEVEL, SUFFIX, sidecar
from ..messages import log_stats


def add_arguments(parser) -> None:
    parser.add_argument("-o", "--output",
                        help="log file: NAME.lcmlog.zst is compressed, any other name a plain LCM log "
                             "(default: rig-YYYYmmdd-HHMMSS.lcmlog.zst, .lcmlog with --raw)")
    parser.add_argument("--raw", action="store_true", help="write a plain LCM log (for lcm-logplayer)")
    parser.add_argument("--zstd-level", type=int, default=DEFAULT_LEVEL,
                        help=f"zstd level of a compressed log (default {DEFAULT_LEVEL})")
    parser.add_argument("--zstd-workers", type=int, default=0,
                        help="zstd worker threads (default 0: compress on the logger's writer thread)")
    parser.add_argument("-c", "--channels", default=".*", help="channel regex (default: all)")
    parser.add_argument("--lcm-url", help="LCM URL (default: LCM_DEFAULT_URL or config/transport.yaml)")
    parser.add_argument("--duration", type=float, help="stop after this many seconds")
    parser.add_argument("--name", default="logger", help="name on PROCESS_STATUS (several loggers on one bus)")


def git_revision() -> str:
    try:
        rev = subprocess.run(["git", "-C", str(REPO_ROOT), "rev-parse", "HEAD"],
                             capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(REPO_ROOT), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True).stdout.strip()
        return rev + ("-dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def metadata(url: str, channels: str) -> dict:
    return {"started": datetime.now(timezone.utc).isoformat(), "command": sys.argv,
            "lcm_url": url, "channels": channels, "git_revision": git_revision(),
            "config_hash": {name: config_hash(name) for name in RIG_NAMES}}


def summarize(path: Path) -> dict:
    stats = log_stats(path)
    return {"messages": {ch: c.count for ch, c in sorted(stats.channels.items())},
            "lost": stats.lost(),
            "reordered": {ch: c.reordered for ch, c in sorted(stats.channels.items()) if c.reordered},
            "undecodable": stats.undecodable}


def run(args) -> int:
    require_isolated("rig log")
    url = lcm_url(args.lcm_url)
    out = Path(args.output or datetime.now().strftime("rig-%Y%m%d-%H%M%S.lcmlog" + ("" if args.raw else SUFFIX)))
    compressed = out.name.endswith(SUFFIX)
    if compressed and args.raw:
        print(f"rig log: --raw writes a plain log; {out} ends in {SUFFIX}", file=sys.stderr)
        return 2
    out.parent.mkdir(parents=True, exist_ok=True)
    meta_path = sidecar(out)
    meta = metadata(url, args.channels)
    meta["compression"] = f"zstd level {args.zstd_level}" if compressed else "none"
    binary = REPO_ROOT / "build" / "tools" / "logger" / "rig_logger"
    if not binary.exists():
        print(f"rig log: {binary} not found; run `make build`", file=sys.stderr)
        return 1
    argv = [str(binary), "--lcm-url", url, "--channels", args.channels, "--output", str(out)]
    if compressed:
        argv += ["--zstd", str(args.zstd_level), "--zstd-workers", str(args.zstd_workers)]
    logger = subprocess.Popen(argv, stdout=subprocess.PIPE, text=True, preexec_fn=die_with_parent)
    if logger.stdout.readline().strip() != "ready":   # subscribed: from here on nothing is missed
        logger.wait()
        print(f"rig log: rig_logger failed to start (status {logger.returncode})", file=sys.stderr)
        return 1
    # its receiving threads (its main thread and liblcm's read thread); the writer and zstd stay normal
    meta["realtime_threads"] = len(realtime.raise_threads_of(logger.pid, "logger_receive", skip="rig_log_writer"))
    stop = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.append(True))
    lc = lcm.LCM(url)
    beat = Heartbeat(lc, args.name)
    beat.state = rig.process_status_t.RUNNING
    started = time.monotonic()
    deadline = started + args.duration if args.duration else None
    checked = False
    try:
        while not stop and logger.poll() is None and (deadline is None or time.monotonic() < deadline):
            if not checked and time.monotonic() - started > 0.5:
                meta["recv_buffer"] = check_recv_buffer(logger.pid, url)
                checked = True
            beat.metrics["bytes"] = out.stat().st_size if out.exists() else 0
            beat.poll()
            time.sleep(0.05)
    finally:
        if logger.poll() is None:
            meta["kernel_drops"] = socket_drops(logger.pid)
            logger.send_signal(signal.SIGINT)   # the logger drains its queue, flushes and exits
            try:
                logger.wait(timeout=10)
            except subprocess.TimeoutExpired:
                logger.kill()
                logger.wait()
    if logger.returncode not in (0, -signal.SIGINT):
        print(f"rig log: rig_logger exited with status {logger.returncode}", file=sys.stderr)
        return 1
    meta["stopped"] = datetime.now(timezone.utc).isoformat()
    meta.update(summarize(out) if out.exists() else {"messages": {}, "lost": {}})
    meta["file"], meta["bytes"] = out.name, out.stat().st_size if out.exists() else 0
    meta_path.write_text(json.dumps(meta, indent=1))
    total = sum(meta["messages"].values())
    gaps = {ch: n for ch, n in meta["lost"].items() if n}
    drops = meta.get("kernel_drops")
    where = "" if not gaps or drops is None else (
        f" ({drops} datagrams dropped by the kernel at the logger's socket)" if drops else
        " (none dropped by the kernel at the logger's socket: lost before it)")
    print(f"rig log: {total} messages in {out} ({out.stat().st_size / 1e6:.1f} MB); "
          f"sequence gaps: {gaps or 'none'}{where}", file=sys.stderr)
    return 0


def socket_drops(pid: int) -> int | None:
    """Datagrams the kernel dropped at the logger's sockets (a full receive
    buffer): tells a gap lost at the logger from one lost before it."""
    sockets = udp_socket_memory(pid)
    return sum(s.get("d", 0) for s in sockets) if sockets else None


def check_recv_buffer(pid: int, url: str) -> dict:
    """The kernel doubles SO_RCVBUF; an effective buffer below the request means
    the host's net.core.rmem_max capped it and large frames may be dropped."""
    wanted = requested_recv_buf(url)
    sizes = socket_recv_buffers(pid)
    ok = wanted is None or (bool(sizes) and max(sizes) >= wanted)
    if not ok:
        print(f"rig log: warning: receive buffer {max(sizes, default=0)} B < requested {wanted} B "
              "(raise net.core.rmem_max on the host); camera frames may be lost", file=sys.stderr)
    return {"requested": wanted, "effective": max(sizes, default=None), "ok": ok}
