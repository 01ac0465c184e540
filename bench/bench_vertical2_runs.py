"""`rig run --rig vertical2` repeated over both laws and both square waves:
how many complete, how many have a window marked invalid, and what the
independent checker (../shared/tools/verify_can.py) says of each run folder.

    tools/isolate .venv/bin/python bench/bench_vertical2_runs.py [--runs 10] [--busy]
"""
from __future__ import annotations

import argparse
import itertools
import json
import subprocess
import sys
import tempfile
from pathlib import Path

from rigcommon.config import REPO_ROOT
from rigcommon.netns import require_isolated

RIG = str(REPO_ROOT / ".venv" / "bin" / "rig")
VERIFY = REPO_ROOT.parent / "shared" / "tools" / "verify_can.py"


def verify(run_dir: Path) -> dict:
    if not VERIFY.exists():
        return {}
    out = subprocess.run([sys.executable, str(VERIFY), str(run_dir), "--strict-timing"], capture_output=True,
                         text=True, cwd=REPO_ROOT).stdout
    line = next((x for x in out.splitlines() if x.startswith("Findings:")), "")
    words = line.replace(",", "").split()
    nums = [int(w) for w in words if w.isdigit()]
    return {"violations": nums[0] if nums else -1, "timing": nums[2] if len(nums) > 2 else -1,
            "strict_pass": "RESULT: PASS" in out,
            "violation_findings": [x.strip()[:200] for x in out.splitlines() if x.strip().startswith("VIOLATION")]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--busy", action="store_true", help="one core kept busy (bench/busy_core.py)")
    args = ap.parse_args()
    require_isolated("bench_vertical2_runs")
    sys.path.insert(0, str(Path(__file__).parent))
    from busy_core import busy_core
    combos = itertools.cycle(itertools.product(("pd", "pd-rbf"), ("square-x", "square-y")))
    rows = []
    with tempfile.TemporaryDirectory() as d, (busy_core(seconds=3600) if args.busy else _nothing()):
        for k in range(args.runs):
            law, task = next(combos)
            runs = Path(d) / f"run{k}"
            proc = subprocess.run([RIG, "run", "--rig", "vertical2", "--law", law, "--task", task, "--no-report",
                                   "--runs-dir", str(runs)], capture_output=True, text=True)
            results = runs / "latest" / "results.json"
            timing = json.loads(results.read_text())[0]["timing"] if results.exists() else {}
            row = {"law": law, "task": task, "exit": proc.returncode, "valid": timing.get("valid"),
                   "invalid_reasons": timing.get("invalid_reasons"), **verify(runs / "latest")}
            if proc.returncode:
                row["error"] = proc.stderr.strip().splitlines()[-1][:200] if proc.stderr.strip() else ""
            print(json.dumps(row), flush=True)
            rows.append(row)
    result = {"runs": float(len(rows)), "completed": float(sum(r["exit"] == 0 for r in rows)),
              "timing_valid": float(sum(bool(r["valid"]) for r in rows)),
              "verify_violations": float(sum(max(0, r.get("violations", 0)) for r in rows)),
              "verify_strict_pass": float(sum(bool(r.get("strict_pass")) for r in rows))}
    print("RESULT " + json.dumps(result))
    return 0


class _nothing:
    def __enter__(self):
        return None

    def __exit__(self, *exc):
        return False


if __name__ == "__main__":
    sys.exit(main())
