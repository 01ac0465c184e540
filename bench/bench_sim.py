#!/usr/bin/env python3
"""Benchmark of the full simulator process (run inside tools/isolate):

    tools/isolate .venv/bin/python bench/bench_sim.py [--rig powercube7] [--seconds 20]

Starts `sim_arm`, lets it render every camera and step the physics, and
meanwhile polls every module over CAN (0x62 get, as a bridge between
commands does) at --can-rate Hz per module. Reports, from the simulator's own
PROCESS_STATUS: real-time factor, overruns, physics step time, render time
per camera; from the subscriber: frames per second per camera; from the CAN
client: reply latency percentiles; from /proc: CPU use of the process.
Prints a markdown table row block for bench/RESULTS.md.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import select
import signal
import statistics
import subprocess
import sys
import threading
import time
from collections import Counter, defaultdict

import can
import lcm

import rig as rigtypes
from powercube import codec as c
from rigcommon.config import load_rig

URL = "udpm://239.255.76.67:7751?ttl=0&recv_buf_size=2097152"


def cpu_seconds(pid: int) -> float:
    """User + system CPU of a process and its live children (the render worker)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    total = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as f:
            children = [int(c) for c in f.read().split()]
    except OSError:
        children = []
    return total + sum(cpu_seconds(c) for c in children)


def can_poller(ids, rate, stop, latencies):
    bus = can.Bus(interface="udp_multicast", channel="239.74.163.2", fd=False)
    period = 1.0 / (rate * len(ids))
    try:
        k = 0
        next_t = time.monotonic()
        while not stop.is_set():
            mid = ids[k % len(ids)]
            k += 1
            frame = c.get_param(mid, c.P_POS_STATE_DIO)
            req = c.decode_request(frame)
            t0 = time.monotonic()
            bus.send(frame.to_message())
            end = t0 + 0.2
            while time.monotonic() < end:
                msg = bus.recv(timeout=max(0.0, end - time.monotonic()))
                if msg is not None and c.answers(msg, req):
                    latencies.append(time.monotonic() - t0)
                    break
            else:
                latencies.append(float("inf"))
            next_t += period
            time.sleep(max(0.0, next_t - time.monotonic()))
    finally:
        bus.shutdown()


def run(rig_name: str, seconds: float, can_rate: float) -> dict:
    rig = load_rig(rig_name)
    lc = lcm.LCM(URL)
    counts = Counter()
    statuses = []

    def on(channel, data):
        counts[channel] += 1
        if channel == "PROCESS_STATUS":
            msg = rigtypes.process_status_t.decode(data)
            if msg.name == "sim_arm":
                statuses.append(msg)

    lc.subscribe(".*", on)
    proc = subprocess.Popen([sys.executable, "-m", "sim_arm.main", "--rig", rig_name, "--lcm-url", URL])
    stop = threading.Event()
    latencies: list[float] = []
    try:
        deadline = time.monotonic() + 30
        while not statuses and time.monotonic() < deadline:
            if select.select([lc.fileno()], [], [], 0.1)[0]:
                lc.handle()
        if not statuses:
            raise SystemExit("sim_arm did not start")
        # Reset + home the modules so that the sim sees a bridge-like client.
        poller = threading.Thread(target=can_poller, args=([j.module_id for j in rig.joints], can_rate,
                                                          stop, latencies), daemon=True)
        time.sleep(2.0)   # let start-up settle
        counts.clear()
        statuses.clear()
        cpu0, t0 = cpu_seconds(proc.pid), time.monotonic()
        poller.start()
        while time.monotonic() - t0 < seconds:
            if select.select([lc.fileno()], [], [], 0.1)[0]:
                lc.handle()
        elapsed = time.monotonic() - t0
        cpu = (cpu_seconds(proc.pid) - cpu0) / elapsed
    finally:
        stop.set()
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=10)
    metrics = defaultdict(list)
    for s in statuses[1:]:
        for name, value in zip(s.metric_name, s.metric_value):
            metrics[name].append(value)
    last = dict(zip(statuses[-1].counter_name, statuses[-1].counter_value))
    first = dict(zip(statuses[0].counter_name, statuses[0].counter_value))
    ok = sorted(x for x in latencies if x != float("inf"))
    lost = len(latencies) - len(ok)

    def pct(p):
        return 1e3 * ok[min(len(ok) - 1, int(p * len(ok)))] if ok else float("nan")

    return {
        "rig": rig_name,
        "seconds": elapsed,
        "rtf_mean": statistics.mean(metrics["real_time_factor"]),
        "rtf_min": min(metrics["real_time_factor"]),
        "overruns": last["overruns"] - first["overruns"],
        "step_us": statistics.mean(metrics["step_us"]),
        "render_ms": {c.name: statistics.mean(metrics[f"render_ms_{c.name}"]) for c in rig.cameras},
        "fps": {c.name: counts[c.channel] / elapsed for c in rig.cameras},
        "configured_fps": {c.name: c.rate_hz for c in rig.cameras},
        "cpu": cpu,
        "can_polls": len(latencies),
        "can_lost": lost,
        "can_ms": (pct(0.5), pct(0.99), 1e3 * ok[-1] if ok else float("nan")),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rig", action="append", help="rig(s) to run (default: both)")
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--can-rate", type=float, default=100.0, help="0x62 polls per module per second")
    args = ap.parse_args()
    machine = f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"
    print(f"machine: {machine}")
    print("| rig | RTF mean (min) | overruns | physics step | render per frame | frames/s (configured) | sim CPU | CAN 0x62 reply p50 / p99 / max (lost) |")
    print("|---|---|---|---|---|---|---|---|")
    result = {}
    for name in args.rig or ["powercube7", "vertical2"]:
        r = run(name, args.seconds, args.can_rate)
        result.update({f"{name}_rtf_mean": r["rtf_mean"], f"{name}_rtf_min": r["rtf_min"],
                       f"{name}_step_us": r["step_us"], f"{name}_can_p99_ms": r["can_ms"][1]})
        result.update({f"{name}_fps_{k}": v for k, v in r["fps"].items()})
        render = ", ".join(f"{k} {v:.1f} ms" for k, v in r["render_ms"].items())
        fps = ", ".join(f"{k} {v:.1f} ({r['configured_fps'][k]:.0f})" for k, v in r["fps"].items())
        p50, p99, pmax = r["can_ms"]
        print(f"| {name} | {r['rtf_mean']:.4f} ({r['rtf_min']:.4f}) | {r['overruns']} | {r['step_us']:.0f} µs | "
              f"{render} | {fps} | {100 * r['cpu']:.0f} % | {p50:.2f} / {p99:.2f} / {pmax:.2f} ms "
              f"({r['can_lost']} of {r['can_polls']}) |", flush=True)
    print("RESULT " + json.dumps(result))


if __name__ == "__main__":
    main()
