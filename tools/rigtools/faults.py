"""rig faults: run the fault-injection suite (tests/faults) and write
docs/FAULTS.md from the rows its tests record (tests/faults/conftest.py,
fixture `fault_row`): one row per case with what was injected, what the rig
did, the measured figures and pass/fail. Arguments it does not know go to
pytest (`rig faults -k can`, `rig faults tests/faults/test_rig_commands.py`).
Exit status 1 when any test failed."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

from rigcommon.config import REPO_ROOT

PASS_THROUGH = True
OUT = REPO_ROOT / "build" / "faults"      # rows/ and outcomes.jsonl, written by tests/faults/conftest.py
SUITE = "tests/faults"


def add_arguments(parser) -> None:
    parser.add_argument("--out", default=str(REPO_ROOT / "docs" / "FAULTS.md"), help="report file")


def run(args) -> int:
    from .orchestration.launcher import reexec_isolated
    reexec_isolated()
    shutil.rmtree(OUT, ignore_errors=True)
    OUT.mkdir(parents=True)
    # Test files or node ids among the arguments run instead of the whole suite.
    chosen = any((REPO_ROOT / a.split("::")[0]).exists() for a in args.passed if not a.startswith("-"))
    cmd = [sys.executable, "-m", "pytest", *([] if chosen else [SUITE]), "-p", "no:cacheprovider", "-q",
           *args.passed]
    print("rig faults:", " ".join(cmd), flush=True)
    t0 = time.monotonic()
    result = subprocess.run(cmd, cwd=REPO_ROOT, env={**os.environ, "RIG_FAULTS_OUT": str(OUT)})
    seconds = time.monotonic() - t0
    rows = [json.loads(p.read_text()) for p in sorted((OUT / "rows").glob("*.json"))]
    outcomes = read_outcomes(OUT / "outcomes.jsonl")
    text = report(rows, outcomes, ["rig", "faults", *args.passed], seconds, result.returncode)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    failed = [t for t, o in outcomes.items() if o == "failed"]
    print(f"rig faults: {len(rows)} rows, {len(failed)} failed tests, pytest exit {result.returncode}; wrote {out}")
    return 0 if result.returncode == 0 and not failed else 1


def read_outcomes(path: Path) -> dict[str, str]:
    """nodeid -> passed | failed | skipped (failed if any phase failed), or "passed on the
    second run" for a test that failed while the machine stopped a vCPU
    (rigcommon.pytest_machine_stall) and then passed."""
    outcomes: dict[str, str] = {}
    rerun: set[str] = set()
    if path.exists():
        for line in path.read_text().splitlines():
            item = json.loads(line)
            if item["outcome"] == "rerun":
                rerun.add(item["test"])
            elif outcomes.get(item["test"]) != "failed":
                outcomes[item["test"]] = item["outcome"]
    return {t: "passed on the second run" if o == "passed" and t in rerun else o for t, o in outcomes.items()}


def machine() -> str:
    model = "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{model}, {os.cpu_count()} cores"


def git_revision() -> str:
    try:
        return subprocess.run(["git", "describe", "--always", "--dirty"], cwd=REPO_ROOT, capture_output=True,
                              text=True, timeout=10).stdout.strip() or "unknown"
    except (OSError, subprocess.TimeoutExpired):
        return "unknown"


def cell(text) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def report(rows: list[dict], outcomes: dict[str, str], command: list[str], seconds: float, exit_code: int) -> str:
    lines = ["# Fault injection results", "",
             "Written by `rig faults` (`make faults`) from the rows the tests in `tests/faults/` record;",
             "do not edit by hand. README.md § Fault injection says how to add a case.", "",
             f"* date: {datetime.now(timezone.utc).strftime('%Y-%m-%d %H:%M UTC')}",
             f"* git revision: {git_revision()}",
             f"* machine: {machine()}",
             f"* command: `{' '.join(command)}` ({seconds:.0f} s, pytest exit status {exit_code})", "",
             "| case | injected | what the rig did | measured | result |",
             "|---|---|---|---|---|"]
    for row in sorted(rows, key=lambda r: r["case"]):
        outcome = outcomes.get(row["test"], "not run")
        ok = row["passed"] and outcome.startswith("passed")
        result = ("pass" + ("" if outcome == "passed" else " (on the second run: the first failed while the "
                            "machine stopped a vCPU)")) if ok else "fail" + ("" if not row["passed"] else f" (test {outcome})")
        if outcome == "skipped" and not row["passed"]:
            result = "blocked (see what the rig did)"   # a case that cannot run on this machine
        lines.append("| " + " | ".join(cell(row[k]) for k in ("case", "injected", "behaviour", "figure"))
                     + f" | {result} |")
    with_rows = {row["test"] for row in rows}
    missing = sorted(t for t in outcomes if t not in with_rows)
    if missing:
        lines += ["", "Tests that ran but wrote no row:", ""]
        lines += [f"* `{t}`: {outcomes[t]}" for t in missing]
    return "\n".join(lines) + "\n"
