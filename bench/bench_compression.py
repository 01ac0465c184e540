"""The two ways to keep a run's log small, measured on a real run's log.

    .venv/bin/python bench/bench_compression.py [LOG]      (default: runs/latest)

A. the whole LCM event log through zstd (what `rig log` does): size and
   single-thread compression speed per level;
B. every camera frame compressed losslessly on its own before it goes on the
   wire (PNG as a camera driver or image_t.pixel_format would, and per-frame
   zstd), the rest of the log left plain: total size, and the encode and
   decode time per frame that the camera process and vision_proc would pay
   on the latency path.

Needs no network. Prints one RESULT {json} line.
"""
from __future__ import annotations

import argparse
import io
import json
import sys
import time
from pathlib import Path

import numpy as np
import zstandard
from PIL import Image

import rig
from rigcommon.config import REPO_ROOT
from rigtools.logs.logfile import record, resolve_log
from rigtools.messages import read_log


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("log", nargs="?", default=str(REPO_ROOT / "runs" / "latest"))
    ap.add_argument("--frames", type=int, default=300, help="frames to time option B on")
    args = ap.parse_args()
    log = resolve_log(args.log)
    plain = bytearray()
    frames, other = [], 0
    for e in read_log(log):
        rec = record(e)
        plain += rec
        if e.channel.startswith("CAMERA"):
            frames.append(rig.image_t.decode(e.data))
        else:
            other += len(rec)
    raw = len(plain)
    out = {"log": str(log), "raw_mb": raw / 1e6, "frames": len(frames), "seconds_recorded": None}
    print(f"{log}: plain {raw / 1e6:.1f} MB, {len(frames)} camera frames, {other / 1e6:.1f} MB of other events")
    for level in (1, 3, 9):
        t0 = time.perf_counter()
        size = len(zstandard.ZstdCompressor(level=level).compress(bytes(plain)))
        dt = time.perf_counter() - t0
        out[f"A_zstd{level}_mb"], out[f"A_zstd{level}_ratio"] = size / 1e6, raw / size
        out[f"A_zstd{level}_mb_s"] = raw / 1e6 / dt
        print(f"A. whole log, zstd level {level}: {size / 1e6:.2f} MB, ratio {raw / size:.0f}, "
              f"{raw / 1e6 / dt:.0f} MB/s on one core")
    sample = frames[:: max(1, len(frames) // args.frames)][: args.frames]
    for name, enc, dec in (
            ("png6", lambda f: png(f, 6), unpng),
            ("png1", lambda f: png(f, 1), unpng),
            ("zstd1", lambda f: zstandard.ZstdCompressor(level=1).compress(f.data),
             lambda b: zstandard.ZstdDecompressor().decompress(b)),
            ("zstd3", lambda f: zstandard.ZstdCompressor(level=3).compress(f.data),
             lambda b: zstandard.ZstdDecompressor().decompress(b))):
        t0 = time.perf_counter()
        blobs = [enc(f) for f in sample]
        t_enc = (time.perf_counter() - t0) / len(sample)
        t0 = time.perf_counter()
        for b in blobs:
            dec(b)
        t_dec = (time.perf_counter() - t0) / len(sample)
        per_frame = sum(map(len, blobs)) / len(blobs)
        total = other + per_frame * len(frames)
        out[f"B_{name}_mb"], out[f"B_{name}_ratio"] = total / 1e6, raw / total
        out[f"B_{name}_encode_ms"], out[f"B_{name}_decode_ms"] = 1e3 * t_enc, 1e3 * t_dec
        print(f"B. frames as {name}: {per_frame / 1e3:.1f} kB/frame, log {total / 1e6:.2f} MB (ratio {raw / total:.0f}), "
              f"encode {1e3 * t_enc:.2f} ms + decode {1e3 * t_dec:.2f} ms per frame")
    print("RESULT " + json.dumps(out))
    return 0


def png(frame, level: int) -> bytes:
    mode, channels = ("RGB", 3) if frame.pixel_format == rig.image_t.RGB8 else ("L", 1)
    pixels = np.frombuffer(frame.data, np.uint8).reshape(frame.height, frame.row_stride)[:, :frame.width * channels]
    buf = io.BytesIO()
    Image.fromarray(pixels.reshape(frame.height, frame.width, channels).squeeze()).save(buf, "PNG",
                                                                                        compress_level=level)
    return buf.getvalue()


def unpng(blob: bytes) -> bytes:
    return np.asarray(Image.open(io.BytesIO(blob))).tobytes()


if __name__ == "__main__":
    sys.exit(main())
