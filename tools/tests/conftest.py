import subprocess
import sys
from pathlib import Path

import pytest

from rigcommon.config import REPO_ROOT

sys.path.insert(0, str(REPO_ROOT / "tests"))   # tests/rig_processes.py


@pytest.fixture(scope="session")
def recorded_run(tmp_path_factory):
    """A real, short run folder of the whole rig (issue 15 tests): the
    launcher's own process specs — rig log (compressed), sim_arm, arm_bridge,
    vision_proc, the controller (ibvs-global) — and `rig scenario` running
    the positioning task against them into results.json, so that the log
    holds every channel (cameras, truth, joint status and CAN frames,
    features, commands, controller and process status, target) and the
    folder real results."""
    from rig_processes import Bus, started, wait_accepting
    from rigtools.orchestration.process_table import names_for

    run_dir = tmp_path_factory.mktemp("runs") / "20261216-000000"
    run_dir.mkdir()
    bus = Bus()
    names = names_for("powercube7")       # every process of the table
    with started(names, "powercube7", run_dir, bus, law="ibvs-global"):
        wait_accepting(bus)
        scenario = subprocess.run([str(REPO_ROOT / ".venv" / "bin" / "rig"), "scenario", "--rig", "powercube7",
                                   "--law", "ibvs-global", "--task", "positioning", "--json",
                                   str(run_dir / "results.json")], capture_output=True, text=True, timeout=300)
        assert scenario.returncode == 0, scenario.stdout[-2000:] + scenario.stderr[-2000:]
    return run_dir
