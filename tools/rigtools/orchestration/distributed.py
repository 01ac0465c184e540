"""rig run-distributed: the rig over three "hosts" — network namespaces on one
bridge (hosts.py); each process runs on the host its entry in process_table.py
names: robot runs sim_arm and arm_bridge (the CAN bus stays on its loopback),
vision runs vision_proc, control runs the controller, the logger and the
scenario (the launcher itself). LCM crosses the bridge with ttl=1.
Options are those of `rig run`. Afterwards the run folder gets `links.md`, the
latency of every host-to-host link measured by one logger per host, and the
same table is appended to report.md."""
from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np

import rig
from rigcommon.config import lcm_url

from . import launcher
from .hosts import Hosts
from ..messages import read_log
from .process_table import HOSTS, LAUNCHER_HOST, host_log, host_of


def add_arguments(parser) -> None:
    launcher.add_arguments(parser)
    parser.add_argument("--link-loss", type=float, default=0.0, metavar="FRACTION",
                        help="each host drops this fraction of the packets it receives from the bridge")
    parser.add_argument("--link-delay", default=None, metavar="MS[:JITTER_MS]",
                        help="each host receives the others' LCM traffic MS ± JITTER_MS late (e.g. 5:5)")


def link_latencies(run_dir: Path) -> dict[tuple[str, str, str], list[float]]:
    """(from host, to host, channel) -> latencies in ms: the receiving host's
    logger time minus the publisher's utime, for the messages stamped when
    published (PROCESS_STATUS of every process, ARM_STATUS of the bridge)."""
    out: dict[tuple[str, str, str], list[float]] = {}
    logs = {LAUNCHER_HOST: run_dir / "rig.lcmlog.zst",
            **{h: run_dir / host_log(h) for h in HOSTS if h != LAUNCHER_HOST}}
    for to, log in logs.items():
        if not log.exists():
            continue
        for e in read_log(log, "^(PROCESS_STATUS|ARM_STATUS)$"):
            if e.channel == "PROCESS_STATUS":
                msg = rig.process_status_t.decode(e.data)
                source = host_of(msg.name)
            else:
                msg, source = rig.joint_status_t.decode(e.data), host_of("arm_bridge")
            out.setdefault((source, to, e.channel), []).append((e.timestamp - msg.utime) / 1e3)
    return out


def links_table(latencies) -> str:
    rows = ["| from | to | channel | messages | p50 ms | p99 ms | max ms |", "|---|---|---|---|---|---|---|"]
    for (src, dst, ch), v in sorted(latencies.items()):
        a = np.asarray(v)
        rows.append(f"| {src} | {dst}{' (same host)' if src == dst else ''} | {ch} | {len(a)} | "
                    f"{np.percentile(a, 50):.3f} | {np.percentile(a, 99):.3f} | {a.max():.3f} |")
    return "\n".join(rows)


def strip_option(argv: list[str], option: str) -> list[str]:
    """argv without `option VALUE` / `option=VALUE` (an option of this command only)."""
    out, skip = [], False
    for a in argv:
        if skip:
            skip = False
        elif a == option:
            skip = True
        elif not a.startswith(option + "="):
            out.append(a)
    return out


def parse_delay(text: str) -> tuple[float, float]:
    """'5:5' -> (0.005, 0.005) s; '5' -> (0.005, 0.0)."""
    try:
        parts = [float(x) for x in text.split(":")]
    except ValueError:
        parts = []
    if len(parts) not in (1, 2) or any(x < 0 for x in parts) or (len(parts) == 2 and parts[1] > parts[0]):
        raise SystemExit(f"rig run-distributed: --link-delay {text!r}: expected MS or MS:JITTER_MS, "
                         "0 <= JITTER_MS <= MS")
    return parts[0] / 1e3, (parts[1] if len(parts) == 2 else 0.0) / 1e3


def distributed_url(url: str) -> str:
    return re.sub(r"ttl=\d+", "ttl=1", url) if "ttl=" in url else url + ("&" if "?" in url else "?") + "ttl=1"


def run(args) -> int:
    launcher.reexec_isolated()
    url = distributed_url(lcm_url(args.lcm_url))
    passthrough = strip_option(strip_option(sys.argv[2:], "--link-loss"), "--link-delay")
    delay = parse_delay(args.link_delay) if args.link_delay else None
    Path(args.runs_dir).mkdir(parents=True, exist_ok=True)
    with Hosts(HOSTS) as hosts:
        if args.link_loss > 0:
            hosts.drop_incoming(args.link_loss)
            launcher.say(f"every host drops {100 * args.link_loss:g} % of the packets it receives from the bridge")
        if delay is not None:
            group = re.match(r"udpm://([0-9.]+)", url).group(1)
            hosts.delay_incoming(*delay, group, stats_dir=args.runs_dir)
            launcher.say(f"every host receives the others' LCM traffic {1e3 * delay[0]:g} ± "
                         f"{1e3 * delay[1]:g} ms late (nftables + rigtools.orchestration.delay_relay)")
        for name in HOSTS:
            launcher.say(f"host {name}: {hosts.address(name)} (namespace of pid {hosts.holders[name].pid})")
        argv = hosts.enter(LAUNCHER_HOST, str(launcher.VENV_BIN / "rig"), "run", *passthrough, "--lcm-url", url,
                           *(f"--host={h}={hosts.holders[h].pid}" for h in HOSTS if h != LAUNCHER_HOST))
        inner = subprocess.Popen(argv, env=dict(os.environ, RIG_NETNS="distributed"))
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda s, _f: inner.send_signal(s))
        code = inner.wait()
    run_dir = (Path(args.runs_dir) / "latest").resolve()
    latencies = link_latencies(run_dir)
    if latencies:
        table = links_table(latencies)
        (run_dir / "links.md").write_text("# Per-link latency\n\n" + table + "\n")
        report = run_dir / "report.md"
        if report.exists():
            report.write_text(report.read_text() + "\n## Per-link latency (run-distributed)\n\n" + table + "\n")
        print("\nper-link latency (receiving host's logger − publisher's utime):\n" + table)
    return code
