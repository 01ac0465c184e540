"""Shared infrastructure of the fault-injection suite.

Every test records one row per case with `fault_row(case, injected,
behaviour, figure, passed)` *before* it asserts, so that a failing case
shows as "fail" in docs/FAULTS.md (written by `rig faults`). Rows go to
build/faults/rows/<case-slug>.json, outcomes to build/faults/outcomes.jsonl.
"""
from __future__ import annotations

import json
import os
import re
from pathlib import Path

import pytest

from rigcommon.config import REPO_ROOT


def out_dir() -> Path:
    return Path(os.environ.get("RIG_FAULTS_OUT", REPO_ROOT / "build" / "faults"))


def slug(case: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", case.lower()).strip("-")


@pytest.fixture
def fault_row(request):
    """record(case, injected, behaviour, figure, passed) -> the row written."""
    def record(case: str, injected: str, behaviour: str, figure: str, passed: bool) -> dict:
        rows = out_dir() / "rows"
        rows.mkdir(parents=True, exist_ok=True)
        row = {"case": case, "injected": injected, "behaviour": behaviour, "figure": figure,
               "passed": bool(passed), "test": request.node.nodeid}
        (rows / f"{slug(case)}.json").write_text(json.dumps(row, indent=1) + "\n")
        return row
    return record


def pytest_runtest_logreport(report):
    """Each test's outcome, for the rows' result column and the tests that wrote none."""
    if report.when == "call" or report.outcome != "passed":
        out = out_dir()
        out.mkdir(parents=True, exist_ok=True)
        with open(out / "outcomes.jsonl", "a") as f:
            f.write(json.dumps({"test": report.nodeid, "when": report.when, "outcome": report.outcome}) + "\n")


@pytest.fixture
def rig_run(tmp_path):
    """rig_run(*args) -> RigRun; every run and its recorder are stopped at teardown,
    whether the test passed or failed (a recorder left running publishes into
    every later test)."""
    from .rig_run import RigRun
    runs = []

    def start(*args):
        runs.append(RigRun(tmp_path, *args))
        return runs[-1]
    yield start
    for run in runs:
        run.abort()


# ---------------------------------------------------------------- the arm under test
ARM_RIG_PORT = 7681


class ArmRig:
    """sim_arm + arm_bridge (powercube7) on their own LCM port, past the bridge's start guard."""

    def __init__(self, mon, procs: list, run_dir: Path):
        self.mon, self.procs, self.run_dir = mon, procs, run_dir
        self.restarts = 0

    def proc(self, name: str):
        return next(p for p in self.procs if p.name == name)

    def alive(self) -> bool:
        return all(p.exit_code() is None for p in self.procs)

    @property
    def session(self) -> int:
        return self.mon.latest["ARM_STATUS"].session

    def restart_bridge(self) -> None:
        """A new arm_bridge run (a new session id), waited for past its start guard."""
        from types import SimpleNamespace

        from rig_processes import READY_TIMEOUT_S
        from rigcommon.config import process_config
        from rigtools.orchestration.process_table import process_specs
        k = next(i for i, p in enumerate(self.procs) if p.name == "arm_bridge")
        old_session = self.session
        self.procs[k].stop()
        self.restarts += 1
        args = SimpleNamespace(rig="powercube7", law="ksom", lcm_url=self.mon.url)
        new = process_specs(args, self.run_dir / f"restart{self.restarts}", None)["arm_bridge"]
        new.start()
        self.procs[k] = new      # started() stops whatever is in this list at the end
        assert self.mon.spin(READY_TIMEOUT_S, until=lambda: self.mon.running.get("arm_bridge") == new.pid
                             and self.mon.latest["ARM_STATUS"].session != old_session), new.tail(30)
        guard = float(process_config("bridge", "powercube7")["start_guard_s"])
        self.mon.spin(guard + 0.3)


@pytest.fixture(scope="module")
def arm_rig(tmp_path_factory):
    """Per test module: its CAN bus is the default udp_multicast group and port,
    which a whole `rig run` of another module must have to itself."""
    from rig_processes import started, wait_accepting

    from .monitor import Monitor, url
    mon = Monitor(url(ARM_RIG_PORT))
    run_dir = tmp_path_factory.mktemp("arm_rig")
    with started(["sim_arm", "arm_bridge"], "powercube7", run_dir, mon, lcm_url=mon.url) as procs:
        wait_accepting(mon)
        yield ArmRig(mon, procs, run_dir)
