"""Highest message rate `rig log` records with zero loss.

Run inside the private namespace: tools/isolate .venv/bin/python bench/bench_logger.py

Two sweeps, each step a fresh logger and a paced publisher in this process:
small messages (target_t, ~100 B) at rising rates, and 320x240 RGB camera
frames (230 kB) at rising rates. A step is lossless when the log holds every
message sent; the result is the highest rate a lossless step achieved (a
publisher that could not send as fast as asked is said to be the limit). Both
sweeps run twice: into a plain log (`rig log --raw`) and into the
zstd-compressed log `rig log` writes by default (`*.lcmlog.zst`).
`--only plain|zstd` runs one of the two.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools" / "tests"))

import rig  # noqa: E402
from rigcommon.netns import require_isolated  # noqa: E402
from rigtools.messages import log_stats  # noqa: E402
from test_logger import start_logger, stop_logger, target  # noqa: E402

SMALL_RATES = (10_000, 20_000, 40_000, 80_000, 160_000, 320_000)
FRAME_RATES = (60, 240, 960, 1920, 3840)


def frame(seq: int) -> bytes:
    m = rig.image_t()
    m.utime, m.seq, m.width, m.height, m.row_stride, m.pixel_format = seq, seq, 320, 240, 960, rig.image_t.RGB8
    m.data = bytes(range(256)) * 900
    m.size = len(m.data)
    return m.encode()


def publish_paced(lc, channel: str, messages: list[bytes], rate: float) -> float:
    """Publish at `rate` per second (busy-paced); returns the rate achieved."""
    t0 = time.perf_counter()
    for i, data in enumerate(messages):
        due = t0 + i / rate
        while time.perf_counter() < due:
            pass
        lc.publish(channel, data)
    return len(messages) / (time.perf_counter() - t0)


def step(tmp: Path, channel: str, make, rate: float, seconds: float, suffix: str = ".lcmlog") -> dict:
    log = tmp / f"{channel}-{rate:g}{suffix}"
    proc, lc = start_logger(log)
    n = max(1, int(rate * seconds))
    messages = [make(i) for i in range(n)]
    achieved = publish_paced(lc, channel, messages, rate)
    time.sleep(0.5)
    stop_logger(proc)
    kept = log_stats(log).channels.get(channel)
    kept_n = kept.count if kept else 0
    size = len(messages[0])
    ratio = n * size / log.stat().st_size
    log.unlink()
    return {"rate": rate, "achieved": achieved, "sent": n, "kept": kept_n, "mb_s": achieved * size / 1e6,
            "ratio": ratio}


def sweep(tmp: Path, channel: str, make, rates, seconds: float, suffix: str = ".lcmlog") -> dict:
    best = None
    for rate in rates:
        r = step(tmp, channel, make, rate, seconds, suffix)
        print(f"  {channel}{suffix}: asked {rate:g}/s, achieved {r['achieved']:.0f}/s, kept {r['kept']} of "
              f"{r['sent']} ({r['mb_s']:.1f} MB/s, file {r['ratio']:.1f}x smaller than the payloads)", flush=True)
        # a lossless step counts at the rate the publisher achieved: past its limit (one publisher's
        # sendmsg to the loopback group, ~22 µs a datagram on these VMs) it sends slower than asked
        publisher_limited = r["achieved"] < 0.9 * rate
        if r["kept"] == r["sent"] and (best is None or r["achieved"] > best["achieved"]):
            best = {**r, "publisher_limited": publisher_limited}
        if publisher_limited:               # the publisher, not the logger, is the limit from here on
            break
    return best or {"rate": 0.0, "achieved": 0.0, "mb_s": 0.0, "ratio": float("nan"), "publisher_limited": False}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=2.0, help="length of each step")
    ap.add_argument("--only", choices=["plain", "zstd"], help="one kind of log only")
    ap.add_argument("--sweep", choices=["small", "frames"], help="one sweep only")
    args = ap.parse_args()
    require_isolated("bench_logger")
    result = {}
    with tempfile.TemporaryDirectory() as d:
        for kind, suffix, prefix in (("plain", ".lcmlog", ""), ("zstd", ".lcmlog.zst", "zstd_")):
            if args.only and args.only != kind:
                continue
            none = {"rate": float("nan"), "achieved": float("nan"), "mb_s": float("nan"), "ratio": float("nan")}
            small = none if args.sweep == "frames" else sweep(Path(d), "TARGET", target, SMALL_RATES, args.seconds, suffix)
            frames = none if args.sweep == "small" else sweep(Path(d), "CAMERA", frame, FRAME_RATES, args.seconds, suffix)
            print(f"{kind}: highest lossless: {small['achieved']:.0f} small msg/s; {frames['achieved']:.0f} "
                  f"frames/s = {frames['mb_s']:.1f} MB/s")
            result.update({f"{prefix}small_publisher_limited": float(bool(small.get("publisher_limited"))),
                           f"{prefix}small_msgs_per_s": small["achieved"], f"{prefix}frames_per_s": frames["achieved"],
                           f"{prefix}frames_mb_s": frames["mb_s"], f"{prefix}small_step": small["rate"],
                           f"{prefix}frames_step": frames["rate"]})
            if kind == "zstd":
                result["zstd_small_ratio"], result["zstd_frames_ratio"] = small["ratio"], frames["ratio"]
    print("RESULT " + json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
