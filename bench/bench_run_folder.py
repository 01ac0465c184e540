"""What one default run leaves on disk, and the time to export it to MCAP.

Run inside the private namespace: tools/isolate .venv/bin/python bench/bench_run_folder.py [--folder RUN_DIR]

Without --folder it makes the run itself: `rig run --rig powercube7 --law ksom`
(the default `make run`: positioning, line, ellipse) into a scratch runs
folder. Figures: the run folder's size (and its biggest files), the LCM log
as written (zstd) and as a plain log, the compression ratio, and the wall
time and size of `rig export --mcap` of that run.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rigcommon.config import REPO_ROOT
from rigcommon.netns import require_isolated
from rigtools.logs.logfile import HEADER, iter_events, resolve_log

RIG = str(REPO_ROOT / ".venv" / "bin" / "rig")


def measure(run_dir: Path, scratch: Path) -> dict:
    files = {f.name: f.stat().st_size for f in run_dir.iterdir() if f.is_file()}
    log = resolve_log(run_dir)
    plain = sum(HEADER.size + len(e.channel.encode()) + len(e.data) for e in iter_events(log))
    seconds = (lambda ts: (ts[-1] - ts[0]) / 1e6)([e.timestamp for e in iter_events(log)])
    t0 = time.perf_counter()
    out = scratch / "run.mcap"
    subprocess.run([RIG, "export", str(run_dir), "--mcap", str(out)], check=True, capture_output=True)
    export_s = time.perf_counter() - t0
    biggest = sorted(files.items(), key=lambda kv: -kv[1])[:4]
    print(f"{run_dir}: {sum(files.values()) / 1e6:.1f} MB in {len(files)} files over {seconds:.0f} s recorded; "
          + ", ".join(f"{k} {v / 1e6:.1f} MB" for k, v in biggest))
    print(f"log {log.name}: {log.stat().st_size / 1e6:.1f} MB, plain {plain / 1e6:.1f} MB, "
          f"ratio {plain / log.stat().st_size:.0f}; MCAP export {export_s:.1f} s, {out.stat().st_size / 1e6:.1f} MB")
    return {"folder_mb": sum(files.values()) / 1e6, "log_mb": log.stat().st_size / 1e6, "plain_log_mb": plain / 1e6,
            "ratio": plain / log.stat().st_size, "can_log_mb": files.get("can.log", 0) / 1e6,
            "recorded_s": seconds, "export_s": export_s, "mcap_mb": out.stat().st_size / 1e6}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--folder", help="measure this run folder instead of making a run")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        if args.folder:
            run_dir = Path(args.folder).resolve()
        else:
            require_isolated("bench_run_folder")
            runs = Path(d) / "runs"
            proc = subprocess.run([RIG, "run", "--rig", "powercube7", "--law", "ksom", "--runs-dir", str(runs)],
                                  capture_output=True, text=True)
            if proc.returncode != 0:
                print(proc.stdout[-2000:] + proc.stderr[-2000:], file=sys.stderr)
                return 1
            run_dir = (runs / "latest").resolve()
        result = measure(run_dir, Path(d))
    print("RESULT " + json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
