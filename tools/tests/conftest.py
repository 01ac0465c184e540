import sys
from pathlib import Path

import pytest

from rigcommon.config import REPO_ROOT

sys.path.insert(0, str(REPO_ROOT / "tests"))   # tests/rig_processes.py


@pytest.fixture(scope="session")
def recorded_run(tmp_path_factory):
    """A real, short recording of the whole rig (issue 15 tests): the launcher's
    own process specs — rig log (compressed), sim_arm, arm_bridge, vision_proc,
    the controller (ibvs-global) — with a scored target for 4 s, so that the
    log holds every channel: cameras, truth, joint status and CAN frames,
    features, commands, controller and process status, target."""
    from rig_processes import Bus, started, wait_accepting

    run_dir = tmp_path_factory.mktemp("runs") / "20261216-000000"
    run_dir.mkdir()
    bus = Bus()
    names = ["logger", "sim_arm", "arm_bridge", "vision_proc", "controller"]
    with started(names, "powercube7", run_dir, bus, law="ibvs-global"):
        wait_accepting(bus)
        for k in range(4):
            bus.publish_target([0.05 * (k % 2), 0.65, 0.2], task="positioning", phase="scored")
            bus.spin(1.0)
    return run_dir
