"""Whole-rig figures from a real run: image-to-command latency across
processes, the simulator's real-time factor and camera rates with every
process running (powercube7), and the 2-DOF torque loop's period end to end
through bridge, CAN and simulator (vertical2).

Run inside the private namespace: tools/isolate .venv/bin/python bench/bench_rig.py

Each rig runs one `rig run` task; the figures come from the logger's record:
* latency: for each ARM_COMMAND, its `features_seq` names the VISION_FEATURES
  it answers, whose `source_utime` names the camera images. capture → command
  is the command's log time minus the image's `utime` (stamped when the
  simulator renders the frame, so it includes rendering); publish → command
  starts when the logger received the image, i.e. tracker + controller + two
  LCM hops, the part a real camera's driver would not add to.
* real-time factor and frames per second: sim_arm's PROCESS_STATUS metrics.
* 2-DOF loop: two periods. The commands' (the motion frames to module 1 in the
  run's CAN log): when the loop acts on the arm. ARM_STATUS `utime` steps: the
  bridge stamps each status when it publishes it, after the cycle's acks, so
  its period error is the command's plus the spread of the ack latency.
* camera rates: image messages in the logger's record per second of the
  scored windows (what a user gets; not the simulator's own fps counter,
  which counted frames rendered, including those that reached no one);
  value ages: ARM_STATUS_AGE, p99 of each status's oldest position; STALE
  statuses and simulator lag events (SIM_LAG) from the log; tracking r.m.s.
  from the run's results.json.

`--busy` runs the same with one core kept busy by a Python loop (bench/busy_core.py).
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import resource
import tempfile
import time
from pathlib import Path

import numpy as np

import rig
from powercube import codec as c
from powercube import ids
from rigcommon.config import REPO_ROOT, load_rig
from rigcommon.netns import require_isolated
from rigtools.logs.logfile import resolve_log
from rigtools.messages import read_log

RIG = str(REPO_ROOT / ".venv" / "bin" / "rig")


def run_rig(runs: Path, *args: str) -> tuple[Path, list[dict], float]:
    """One `rig run`; also the CPU the whole rig used, in cores (CPU seconds of the launcher and every
    process it started and reaped, over the run's wall time, start-up and training included)."""
    before, t0 = resource.getrusage(resource.RUSAGE_CHILDREN), time.monotonic()
    proc = subprocess.run([RIG, "run", "--runs-dir", str(runs), "--no-report", *args], capture_output=True, text=True)
    after, wall = resource.getrusage(resource.RUSAGE_CHILDREN), time.monotonic() - t0
    if proc.returncode != 0:
        raise SystemExit(f"rig run {' '.join(args)} failed:\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}")
    cores = (after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime) / wall
    return resolve_log(runs / "latest"), json.loads((runs / "latest" / "results.json").read_text()), cores


def timing_figures(results: list[dict]) -> dict:
    """From the launcher's judgement of the log (tools/rigtools/scoring/timing.py), over every scored window."""
    timing = [r["timing"] for r in results]
    out = {f"camera_hz_min_{ch.lower()}": min(t["camera_hz"][ch] for t in timing) for ch in timing[0]["camera_hz"]}
    ages = [t["position_age_p99_ms"] for t in timing if t["position_age_p99_ms"] is not None]
    out.update({"position_age_ms_p99": max(ages) if ages else float("nan"),
                "stale_statuses": float(sum(t["status_stale"] for t in timing)),
                "sim_lag_events_scored": float(sum(t["sim_lag_events"] for t in timing)),
                "invalid_windows": float(sum(not t["valid"] for t in timing))})
    for r in results:
        if r.get("rms_error_mm") is not None and r["task"] in ("line", "ellipse"):
            out[f"{r['task']}_rms_mm"] = r["rms_error_mm"]
    return out


def pct(values, q) -> float:
    return float(np.percentile(values, q)) if len(values) else float("nan")


def powercube7_figures(log: Path) -> dict:
    cameras = {c.channel for c in load_rig("powercube7").cameras}
    image_seen: dict[int, int] = {}          # image utime -> log time of the later camera's frame
    features: dict[int, tuple[int, int]] = {}
    capture, published, rtf, fps = [], [], [], {}
    for e in read_log(log):
        if e.channel in cameras:
            m = rig.image_t.decode(e.data)
            image_seen[m.utime] = max(image_seen.get(m.utime, 0), e.timestamp)
        elif e.channel == "VISION_FEATURES":
            m = rig.vision_features_t.decode(e.data)
            features[m.seq] = (max(m.source_utime), e.timestamp)
        elif e.channel == "ARM_COMMAND":
            m = rig.joint_command_t.decode(e.data)
            if m.features_seq in features:
                source, _ = features[m.features_seq]
                capture.append((e.timestamp - source) / 1e3)
                if source in image_seen:
                    published.append((e.timestamp - image_seen[source]) / 1e3)
        elif e.channel == "PROCESS_STATUS":
            m = rig.process_status_t.decode(e.data)
            if m.name == "sim_arm" and m.state == rig.process_status_t.RUNNING:
                metrics = dict(zip(m.metric_name, m.metric_value))
                if metrics.get("real_time_factor", 0) > 0:
                    rtf.append(metrics["real_time_factor"])
                for k, v in metrics.items():
                    if k.startswith("fps_"):
                        fps.setdefault(k, []).append(v)
    steady = rtf[2:] or rtf                  # the first heartbeats include start-up
    out = {"latency_capture_ms_p50": pct(capture, 50), "latency_capture_ms_p99": pct(capture, 99),
           "latency_publish_ms_p50": pct(published, 50), "latency_publish_ms_p99": pct(published, 99),
           "commands": float(len(capture)), "sim_rtf_mean": float(np.mean(steady)), "sim_rtf_min": float(np.min(steady))}
    out.update({k: float(np.median(v[2:] or v)) for k, v in fps.items()})
    return out


def period_errors(stamps_s, period_ms: float = 1.0) -> np.ndarray:
    """|step - period| in ms between consecutive stamps (s), past the first tenth (start-up)."""
    steps = np.diff(np.asarray(stamps_s, dtype=float)) * 1e3
    return np.abs(steps[len(steps) // 10:] - period_ms)


def motion_frame_times(can_log: Path, module: int = 1) -> list[float]:
    """Send times (s) of the motion commands to one module, from the run's CAN log (a frame on
    its host→module id whose first byte is SetMotion, 0x0B): when the loop acts on the arm."""
    host_id = f"{ids.ID_SET + module:03X}#{c.CMD_SET_MOTION:02X}"
    times = []
    with can_log.open() as f:
        for line in f:
            fields = line.split()
            if len(fields) >= 3 and fields[2].startswith(host_id):
                times.append(float(fields[0].strip("()")))
    return times


def vertical2_figures(log: Path) -> dict:
    stamps = [rig.joint_status_t.decode(e.data).utime / 1e6 for e in read_log(log, "^ARM_STATUS$")]
    status_err = period_errors(stamps)
    command_err = period_errors(motion_frame_times(log.parent / "can.log"))
    steps = np.diff(stamps)[len(stamps) // 10:]
    return {"loop_hz": float(1.0 / np.mean(steps)),
            "loop_period_error_ms_p50": pct(status_err, 50), "loop_period_error_ms_p99": pct(status_err, 99),
            "command_period_error_ms_p50": pct(command_err, 50),
            "command_period_error_ms_p99": pct(command_err, 99), "loop_cycles": float(len(status_err))}


def measure(names, d: Path) -> dict:
    result = {}
    for name in names:
        if name == "powercube7":
            log, results, cores = run_rig(d / name, "--rig", name, "--law", "ksom", "--feed-forward",
                                          "--task", "line")
            figures = powercube7_figures(log)
        else:
            log, results, cores = run_rig(d / name, "--rig", name, "--law", "pd-rbf", "--task", "square-y",
                                          "--duration", "8")
            figures = vertical2_figures(log)
        figures["rig_cpu_cores"] = cores
        figures.update(timing_figures(results))
        for k, v in figures.items():
            print(f"  {name} {k}: {v:.3f}", flush=True)
        result.update({f"{name}_{k}": v for k, v in figures.items()})
    return result


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rig", action="append", choices=("powercube7", "vertical2"), help="default: both")
    ap.add_argument("--busy", action="store_true", help="with one core kept busy (bench/busy_core.py)")
    args = ap.parse_args()
    require_isolated("bench_rig")
    names = args.rig or ("powercube7", "vertical2")
    with tempfile.TemporaryDirectory() as d:
        if args.busy:
            sys.path.insert(0, str(Path(__file__).parent))
            from busy_core import busy_core
            with busy_core(seconds=900):
                result = measure(names, Path(d))
        else:
            result = measure(names, Path(d))
    print("RESULT " + json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
