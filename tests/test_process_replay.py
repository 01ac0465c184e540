"""Process replay (issue 7 item 5): the committed fixture, recorded by the rig
(tools/record_replay_fixture.py), is replayed lock-step through vision_proc and
the controller; their outputs must match the recorded ones."""
import gzip
import json
import shutil
import subprocess

import pytest

from rigcommon.config import REPO_ROOT, config_hash
from rigtools.models import ensure_model

RIG = str(REPO_ROOT / ".venv" / "bin" / "rig")
FIXTURE = REPO_ROOT / "tests" / "fixtures" / "replay_powercube7.lcmlog.gz"
META = REPO_ROOT / "tests" / "fixtures" / "replay_powercube7.json"


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    assert FIXTURE.stat().st_size <= 3e6
    assert json.loads(META.read_text())["config_hash"] == config_hash("powercube7"), \
        "config changed since the fixture was recorded: re-run tools/record_replay_fixture.py"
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
