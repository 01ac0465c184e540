#!/usr/bin/env python3
"""Records tests/fixtures/replay_powercube7.lcmlog.gz: the first seconds of a
real powercube7 ksom run from vision_proc's first output on (camera frames,
features, status, targets, commands) — whole process lifetimes, so that
replay starts both processes from the state they started in. Re-run after
changing anything that changes vision_proc's or the controller's outputs:
    tools/isolate .venv/bin/python tools/record_replay_fixture.py
"""
import gzip
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import lcm

import rig
from rigcommon.config import REPO_ROOT, replayed_config_hash
from rigtools.messages import read_log

OUT = REPO_ROOT / "tests" / "fixtures" / "replay_powercube7.lcmlog.gz"
CHANNELS = {"CAMERA_LEFT", "CAMERA_RIGHT", "VISION_FEATURES", "ARM_STATUS", "TARGET", "ARM_COMMAND",
            "CONTROLLER_STATUS", "PROCESS_STATUS"}
WINDOW_S = 4.0


def main() -> int:
    with tempfile.TemporaryDirectory(prefix="rig-fixture-") as tmp:
        run = subprocess.run([str(REPO_ROOT / ".venv" / "bin" / "rig"), "run", "--rig", "powercube7", "--law", "ksom",
                              "--task", "positioning", "--runs-dir", tmp, "--no-report"])
        if run.returncode != 0:
            return run.returncode
        log = Path(tmp) / "latest"                 # read_log finds the run's (compressed) log
        start = None
        events = []
        for e in read_log(log):
            if e.channel == "PROCESS_STATUS" and rig.process_status_t.decode(e.data).name == "vision_proc":
                start = e.timestamp - 200_000     # from just before vision_proc started
                break
        for e in read_log(log):
            if start <= e.timestamp <= start + WINDOW_S * 1e6 and e.channel in CHANNELS:
                events.append((e.timestamp, e.channel, bytes(e.data)))
        cut = Path(tmp) / "cut.lcmlog"
        writer = lcm.EventLog(str(cut), "w", overwrite=True)
        for t, ch, data in events:
            writer.write_event(t, ch, data)
        writer.close()
        with open(cut, "rb") as src, gzip.open(OUT, "wb", compresslevel=9) as dst:
            shutil.copyfileobj(src, dst)
    OUT.with_suffix("").with_suffix(".json").write_text(json.dumps(
        {"recorded_by": "tools/record_replay_fixture.py", "config_hash": replayed_config_hash("powercube7"),
         "events": len(events)}, indent=1))
    print(f"wrote {OUT.relative_to(REPO_ROOT)} ({OUT.stat().st_size / 1e6:.2f} MB, {len(events)} events)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
