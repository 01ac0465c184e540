"""Process replay (issue 7 item 5): the committed fixture, recorded by the rig
(tools/record_replay_fixture.py), is replayed lock-step through vision_proc and
the controller; their outputs must match the recorded ones."""
import gzip
import json
import shutil
import subprocess

import pytest

from rigcommon.config import REPO_ROOT, replayed_config_hash
from rigtools.models import ensure_model

RIG = str(REPO_ROOT / ".venv" / "bin" / "rig")
FIXTURE = REPO_ROOT / "tests" / "fixtures" / "replay_powercube7.lcmlog.gz"
META = REPO_ROOT / "tests" / "fixtures" / "replay_powercube7.json"


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    assert FIXTURE.stat().st_size <= 3e6
    # the rig, controller.yaml and vision.yaml: a changed gain changes the recorded outputs
    assert json.loads(META.read_text())["config_hash"] == replayed_config_hash("powercube7"), \
        "config changed since the fixture was recorded: re-run tools/isolate .venv/bin/python tools/record_replay_fixture.py"
    path = tmp_path_factory.mktemp("replay") / "fixture.lcmlog"
    with gzip.open(FIXTURE, "rb") as src, open(path, "wb") as dst:
        shutil.copyfileobj(src, dst)
    return path


def replay(*args):
    return subprocess.run([RIG, "replay", *map(str, args)], capture_output=True, text=True, timeout=600)


def test_vision_proc_replay_matches(log):
    out = replay("--process", "vision_proc", log)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "outputs match the log" in out.stdout


def test_controller_replay_matches(log):
    out = replay("--process", "controller", "--model", ensure_model("powercube7"), log)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "outputs match the log" in out.stdout


def test_a_different_controller_is_a_mismatch(log):
    out = replay("--process", "controller", "--law", "ibvs-global", log)
    assert out.returncode == 1 and "MISMATCH" in out.stdout
    assert "ARM_COMMAND" in out.stdout


def test_replay_of_a_compressed_log_matches(log, tmp_path):
    """Run logs are zstd-compressed (issue 15): process replay reads them as they are."""
    packed = tmp_path / "fixture.lcmlog.zst"
    assert subprocess.run([RIG, "compress", str(log), "-o", str(packed)], capture_output=True).returncode == 0
    assert packed.stat().st_size < log.stat().st_size / 5
    out = replay("--process", "vision_proc", packed)
    assert out.returncode == 0 and "outputs match the log" in out.stdout, out.stdout + out.stderr
    out = replay("--process", "controller", "--model", ensure_model("powercube7"), packed)
    assert out.returncode == 0 and "outputs match the log" in out.stdout, out.stdout + out.stderr


CONTROLLER = str(REPO_ROOT / "build" / "controller_cpp" / "controller")


def test_the_controller_refines_its_map_from_a_recorded_run_into_a_new_model(log, tmp_path):
    """controller --learn (issue 14): the recorded tip features and joints of the
    fixture refine the map; the refined model is written to a new file that a
    later controller loads with --model. The input model is never overwritten."""
    model = ensure_model("powercube7")
    refined = tmp_path / "refined.ksom"
    before = model.read_bytes()
    out = subprocess.run([CONTROLLER, "--rig", "powercube7", "--law", "ksom", "--model", str(model),
                          "--learn", str(refined), "--lcm-url", f"file://{log}?speed=0",
                          "--publish-url", f"file://{tmp_path / 'out.lcmlog'}?mode=w"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    line = next(x for x in out.stderr.splitlines() if "refinements" in x)
    assert int(line.split("controller: ")[1].split()[0]) > 0, line
    assert model.read_bytes() == before
    check = subprocess.run([CONTROLLER, "--rig", "powercube7", "--law", "ksom", "--model", str(refined), "--check"],
                           capture_output=True, text=True, timeout=60)
    assert check.returncode == 0 and "is fine" in check.stdout, check.stdout + check.stderr
    assert refined.read_bytes() != before


def test_learning_into_the_input_model_or_without_a_map_is_refused(tmp_path):
    model = ensure_model("powercube7")
    same = subprocess.run([CONTROLLER, "--rig", "powercube7", "--law", "ksom", "--model", str(model),
                           "--learn", str(model), "--check"], capture_output=True, text=True, timeout=60)
    assert same.returncode == 2 and "is the --model file" in same.stderr, same.stderr
    other = subprocess.run([CONTROLLER, "--rig", "powercube7", "--law", "ibvs-global",
                            "--learn", str(tmp_path / "x.ksom"), "--check"], capture_output=True, text=True, timeout=60)
    assert other.returncode == 2 and "needs law ksom" in other.stderr, other.stderr
