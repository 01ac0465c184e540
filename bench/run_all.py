"""`make bench`: run every benchmark under bench/ (and the C++ ones it names)
several times and rewrite bench/RESULTS.md with, for each figure, the command,
the machine, the date and min / median / max over the repeats.

Runs inside the private network namespace (the Makefile starts it through
tools/isolate): the bridge, simulator, whole-rig and logger benchmarks open
LCM and python-can buses. Each benchmark prints one `RESULT {json}` line; a
benchmark that fails is recorded as failed, not skipped.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

from rigcommon.config import REPO_ROOT
from rigcommon.netns import require_isolated
from rigtools.models import ensure_model

BUILD = REPO_ROOT / "build"
PY = str(REPO_ROOT / ".venv" / "bin" / "python")


def failure_text(output: str, lines: int = 2, width: int = 300) -> str:
    """The last lines of a failed command (the failure, then what the machine did), each cut
    to its first `width` characters, so a long stall list does not hide what failed."""
    tail = [line.strip() for line in output.strip().splitlines() if line.strip()][-lines:]
    return " / ".join(line if len(line) <= width else line[:width] + "…" for line in tail)


@dataclass
class Figure:
    key: str
    name: str
    unit: str
    goal: tuple[str, float] | None = None     # ("<=", 5.0): the median must satisfy it
    limit: str = ""                           # what limits it, shown when the goal is missed

    def met(self, value: float) -> bool | None:
        if self.goal is None or value != value:
            return None
        op, bound = self.goal
        return value <= bound if op == "<=" else value >= bound


@dataclass
class Bench:
    name: str
    argv: list[str]
    figures: list[Figure]
    timed: str | None = None                  # record the wall time of the command under this key
    runs: list[dict] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)

    def command(self) -> str:
        return " ".join(a.replace(str(REPO_ROOT) + "/", "") for a in self.argv)

    def run_once(self) -> None:
        t0 = time.perf_counter()
        proc = subprocess.run(self.argv, capture_output=True, text=True, cwd=REPO_ROOT)
        wall = time.perf_counter() - t0
        lines = [line for line in proc.stdout.splitlines() if line.startswith("RESULT ")]
        if proc.returncode != 0 or (not lines and not self.timed):
            self.failures.append(f"exit {proc.returncode}: {failure_text(proc.stderr or proc.stdout)}")
            return
        result = json.loads(lines[-1][7:]) if lines else {}
        if self.timed:
            result[self.timed] = wall
        self.runs.append(result)


# What limits the logger when it misses a rate (measured 2026-12-16: met on a quiet
# machine, missed at a load average of 8, where the plain log lost too).
LOGGER_LIMIT = ("the logger's receive thread descheduled longer than its socket buffer lasts under other "
                "load on the 2 cores")


def rig_bench(condition: str, extra: list[str]) -> Bench:
    """The whole rig, figures from its own log (bench/bench_rig.py); idle and loaded side by side."""
    ms, hz, x = "ms", "Hz", "×"
    sched = ("Python loops on 2 shared cores (SCHED_FIFO, no PREEMPT_RT, no isolated core) and the host's "
             "load at the hour: the same code's idle runs met it an hour after missing it (bench/STUDIES.md, "
             "session 16)")
    return Bench(f"whole rig, {condition}: cameras, ages, latency (powercube7 ksom line) and the 2-DOF loop",
                 [PY, "bench/bench_rig.py", *extra], [
        Figure("powercube7_camera_hz_min_camera_left", "left camera, frames in the log per scored second", hz,
               (">=", 29.0), "frames the render worker drops"),
        Figure("powercube7_camera_hz_min_camera_right", "right camera, frames in the log per scored second", hz,
               (">=", 29.0), "frames the render worker drops"),
        Figure("powercube7_sim_lag_events_scored", "simulator lag events inside scored windows", "", ("<=", 0),
               "the physics loop preempted for > 50 ms"),
        Figure("powercube7_position_age_ms_p99", "ARM_STATUS position age p99 (7-DOF, 100 Hz)", ms, ("<=", 15.0),
               "acks of 7 modules on a 1 Mbit/s bus model plus " + sched),
        Figure("powercube7_stale_statuses", "ARM_STATUS flagged STALE in scored windows", ""),
        Figure("powercube7_latency_publish_ms_p50", "camera frame published → ARM_COMMAND, median", ms, ("<=", 1.0)),
        Figure("powercube7_latency_publish_ms_p99", "camera frame published → ARM_COMMAND, p99", ms, ("<=", 3.0), sched),
        Figure("powercube7_latency_capture_ms_p99", "frame rendered (image utime) → ARM_COMMAND, p99", ms),
        Figure("powercube7_line_rms_mm", "line r.m.s. (ksom, feed-forward)", "mm"),
        Figure("powercube7_sim_rtf_min", "simulator real-time factor, worst heartbeat", x),
        Figure("powercube7_rig_cpu_cores", "CPU of the whole rig (every process, start-up included), powercube7 line",
               "cores"),
        Figure("vertical2_rig_cpu_cores", "CPU of the whole rig, vertical2 square wave", "cores"),
        Figure("vertical2_camera_hz_min_camera", "2-DOF camera, frames in the log per scored second (50 configured)",
               hz, (">=", 45.0), "frames the render worker drops"),
        Figure("vertical2_position_age_ms_p99", "ARM_STATUS position age p99 (2-DOF, 1 kHz)", ms, ("<=", 3.0), sched),
        Figure("vertical2_loop_hz", "2-DOF torque loop through bridge, CAN, simulator (1 kHz asked)", hz),
        Figure("vertical2_command_period_error_ms_p99", "2-DOF loop period error, p99: its motion commands (CAN log)",
               ms, ("<=", 0.5 if not extra else 1.0), sched),
        Figure("vertical2_loop_period_error_ms_p99", "2-DOF loop period error, p99: ARM_STATUS stamps (after the acks)",
               ms, ("<=", 0.5 if not extra else 1.0), sched + "; plus the ack latency's spread")])


def benches(model: Path, scratch: Path) -> list[Bench]:
    ms, us, hz, x = "ms", "µs", "Hz", "×"
    return [
        Bench("KSOM servo step vs ibvs-global", [str(BUILD / "controller_cpp" / "controller_bench"), "--model", str(model)], [
            Figure("ksom_ns", "ksom step as configured (controller.yaml ksom.servo)", "ns"),
            Figure("ksom_paper_ns", "ksom step, paper-literal (warm-started winner search)", "ns"),
            Figure("ksom_exhaustive_ns", "ksom step, paper-literal (exhaustive winner search)", "ns"),
            Figure("ibvs_global_ns", "ibvs-global step (model LJ, pseudo-inverse)", "ns"),
            Figure("ibvs_local_ns", "ibvs-local step (fixed pseudo-inverse)", "ns"),
            # issue 14: >= 5x must, >= 10x aim
            Figure("ratio_ibvs_global_over_ksom", "ibvs-global / ksom as configured, same run", x, (">=", 5),
                   "the step's k-nearest scan, kernel and blend (~30 / 28 / 33 % by perf); an AVX2 build "
                   "reached 6.2× but was not adopted (controller_cpp/bench/RESULTS.md, 2026-12-24)")]),
        Bench("ksom_train, 500,000 patterns, 7×7×7, one core",
              ["taskset", "-c", "0", str(BUILD / "controller_cpp" / "ksom_train"), "--out", str(scratch / "m.ksom"),
               "--quiet"],
              [Figure("train_s", "ksom_train wall time", "s", ("<=", 5.0), "one core's arithmetic: 500k × 343-node winner search + neighbourhood updates")],
              timed="train_s"),
        Bench("tracker per 320×240 stereo pair", [str(BUILD / "bench" / "bench_tracker"), "5000"], [
            Figure("pair_us_median", "tracker, median of 5000 pairs", us, ("<=", 300)),
            Figure("pair_us_p99", "tracker, p99 of 5000 pairs", us)]),
        rig_bench("idle", []),
        rig_bench("one core kept busy (bench/busy_core.py)", ["--busy"]),
        Bench("rig run --rig vertical2, both laws, both square waves, 10 runs, one core kept busy",
              [PY, "bench/bench_vertical2_runs.py", "--runs", "10", "--busy"], [
            Figure("completed", "runs that completed (no FAULT, no BEYOND_SOFT)", "of 10", (">=", 10),
                   "a bridge FAULT or a module's own limit halting the arm"),
            Figure("timing_valid", "runs whose scored window is valid (no simulator lag, camera ≥ 90 %)", "of 10",
                   (">=", 10), "the physics loop or the renderer preempted"),
            Figure("verify_violations", "verify_can.py violations, all runs", "", ("<=", 0),
                   "not broken down here: bench_vertical2_runs.py prints each run's violation findings"),
            Figure("verify_strict_pass", "runs passing verify_can.py --strict-timing", "of 10", (">=", 10),
                   "acks later than the 0.9 ms window of a 1 kHz cycle (≈ 0.5 ms of it is wire time "
                   "on the 1 Mbit/s bus model; the rest is two Python processes' scheduling)")]),
        Bench("arm_bridge cycle against emulated modules (1 Mbit/s bus model)", [PY, "bench/bench_bridge.py", "--seconds", "5"], [
            Figure("powercube7_100hz_achieved_hz", "7 modules, velocity mode, 100 Hz asked", hz, (">=", 99)),
            Figure("powercube7_100hz_timeout_pct", "7 modules, 100 Hz: requests whose reply timed out", "%"),
            Figure("powercube7_1000hz_achieved_hz", "7 modules, velocity mode, 1 kHz asked: cycles started", hz),
            Figure("powercube7_1000hz_timeout_pct", "7 modules, 1 kHz: requests whose reply timed out (the bus "
                   "model carries ≈ 530–640 such cycles/s; a cycle does not wait for the rest)", "%"),
            Figure("vertical2_1000hz_achieved_hz", "2 modules, torque mode, 1 kHz asked", hz),
            Figure("vertical2_1000hz_timeout_pct", "2 modules, 1 kHz: requests whose reply timed out", "%"),
            Figure("vertical2_1000hz_p99_ms", "2 modules, 1 kHz, period error p99", ms, ("<=", 0.5),
                   "Python scheduling jitter on a shared 2-core VM"),
            Figure("fifo", "both sides at the launcher's real-time priorities (1: yes, 0: SCHED_OTHER)", "")]),
        Bench("simulator alone, a client polling every module at 100 Hz", [PY, "bench/bench_sim.py", "--seconds", "10"], [
            Figure("powercube7_rtf_mean", "powercube7 real-time factor", x, (">=", 0.95),
                   "two cameras rendered by pybullet's TinyRenderer on CPU"),
            Figure("powercube7_step_us", "powercube7 physics step", us),
            Figure("vertical2_rtf_mean", "vertical2 real-time factor", x, (">=", 0.95)),
            Figure("vertical2_step_us", "vertical2 physics step", us)]),
        Bench("rig log: highest lossless rate", [PY, "bench/bench_logger.py"], [
            Figure("small_msgs_per_s", "small messages (target_t) kept with zero loss (≥: the highest rate "
                   "one Python publisher reached)", "msg/s"),
            Figure("frames_per_s", "320×240 RGB frames kept with zero loss (≥: the publisher's limit)", "frames/s",
                   (">=", 60),
                   "the logger's disk writes (the rig needs 60 frames/s: two cameras at 30 Hz)"),
            Figure("frames_mb_s", "the same in MB/s", "MB/s"),
            Figure("zstd_small_msgs_per_s", "compressed log (default): highest rate of small messages kept with "
                   "zero loss (the rate the publisher achieved)", "msg/s", (">=", 80000),
                   "one publisher: its sendmsg to the loopback multicast group costs ~22 µs a datagram on this VM "
                   "(Python 46k, C++ 41k msg/s, 2026-12-25), and the logger kept every message it sent "
                   "(see the next row)"),
            Figure("zstd_small_publisher_limited", "the same: the publisher, not the logger, was the limit "
                   "(1: it sent slower than asked and the logger lost nothing)", ""),
            Figure("zstd_small_step", "the same, the step it was asked for", "msg/s"),
            Figure("zstd_frames_step", "compressed log (default): highest step of 320×240 RGB frames kept with "
                   "zero loss (asked rate)", "frames/s", (">=", 1920),
                   LOGGER_LIMIT),
            Figure("zstd_frames_per_s", "the same, rate the publisher achieved", "frames/s"),
            Figure("zstd_frames_mb_s", "the same in MB/s", "MB/s"),
            Figure("zstd_frames_ratio", "compression ratio of the bench's frames (a repeating pattern: an upper "
                   "bound; a real run's log: see the run folder benchmark)", "×")]),
        Bench("run folder of the default make run (powercube7 ksom, three tasks)", [PY, "bench/bench_run_folder.py"], [
            Figure("folder_mb", "run folder size", "MB", ("<=", 30), "can.log, the bridge's plain-text CAN log"),
            Figure("log_mb", "rig.lcmlog.zst", "MB"),
            Figure("plain_log_mb", "the same log uncompressed", "MB"),
            Figure("ratio", "compression ratio of the run's log", "×"),
            Figure("can_log_mb", "can.log (arm_bridge --can-log, plain text)", "MB"),
            Figure("export_s", "rig export --mcap of the run", "s"),
            Figure("mcap_mb", "the MCAP file", "MB")]),
    ]


def machine() -> str:
    cpu = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                if line.startswith("model name")), platform.machine())
    return f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, Python {platform.python_version()}"


def fmt(v: float) -> str:
    return "—" if v != v else f"{v:.3g}" if abs(v) < 100 else f"{v:.1f}" if abs(v) < 10000 else f"{v:.0f}"


def report(results: list[Bench], repeats: int, started: datetime, took: float, load: str) -> str:
    out = ["# Benchmark results", "",
           "Written by `make bench` (`bench/run_all.py`); do not edit by hand — rerun it. One-off studies "
           "measured by hand (A/B comparisons, probes) are in `bench/STUDIES.md`.", "",
           f"* date: {started:%Y-%m-%d %H:%M} UTC, {took / 60:.1f} min",
           f"* machine: {machine()}",
           f"* load average before the run: {load}",
           f"* every figure: min / median / max over {repeats} runs of its command; a goal applies to the median", ""]
    misses = []
    for b in results:
        out += [f"## {b.name}", "", f"`{b.command()}`", ""]
        if b.failures:
            out += [f"**{len(b.failures)} of {len(b.failures) + len(b.runs)} runs failed:** "
                    + "; ".join(f"`{f}`" for f in b.failures[:2]), ""]
        out += ["| figure | min | median | max | unit | goal | result |", "|---|---|---|---|---|---|---|"]
        for f in b.figures:
            values = [r[f.key] for r in b.runs if f.key in r and r[f.key] == r[f.key]]
            lo, med, hi = (min(values), statistics.median(values), max(values)) if values else (float("nan"),) * 3
            met = f.met(med)
            goal = f"{f.goal[0]} {f.goal[1]:g}" if f.goal else ""
            verdict = "" if met is None else "met" if met else "**missed**"
            out.append(f"| {f.name} | {fmt(lo)} | {fmt(med)} | {fmt(hi)} | {f.unit} | {goal} | {verdict} |")
            if met is False:
                misses.append(f"* {f.name}: {fmt(med)} {f.unit} against {goal} — limited by {f.limit or 'not yet known'}.")
        out.append("")
    out += ["## Missed goals and what limits them", ""] + (misses or ["none"]) + [""]
    return "\n".join(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--only", help="run only benchmarks whose name contains this")
    ap.add_argument("--out", default=str(REPO_ROOT / "bench" / "RESULTS.md"))
    args = ap.parse_args()
    require_isolated("make bench")
    started, t0, load = datetime.now(timezone.utc), time.monotonic(), " ".join(Path("/proc/loadavg").read_text().split()[:3])
    model = ensure_model("powercube7", lambda text: print(f"bench: {text}", flush=True))
    with tempfile.TemporaryDirectory() as d:
        selected = [b for b in benches(model, Path(d)) if not args.only or args.only in b.name]
        for b in selected:
            for i in range(args.repeats):
                print(f"bench: {b.name} ({i + 1}/{args.repeats})", flush=True)
                b.run_once()
    text = report(selected, args.repeats, started, time.monotonic() - t0, load)
    Path(args.out).write_text(text)
    print(text)
    return 1 if any(b.failures for b in selected) else 0


if __name__ == "__main__":
    sys.exit(main())
