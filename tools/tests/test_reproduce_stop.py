"""A stopped `make reproduce` leaves nothing running: every program it starts
(ksom_train, ksom_analyze, the kinematic study, each `rig run`) dies with it
(PR_SET_PDEATHSIG). Before, stopping it during the 50 s kinematic study left
ksom_experiment computing on alone."""
import os
import signal
import subprocess
import time
from pathlib import Path

from rigcommon.config import REPO_ROOT

RIG = REPO_ROOT / ".venv" / "bin" / "rig"


def running(marker: str) -> list[int]:
    """Live (not zombie) processes whose command line contains `marker`."""
    pids = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            cmdline = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode()
            state = (proc / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if marker in cmdline and state != "Z":
            pids.append(int(proc.name))
    return pids


def test_stopping_reproduce_during_the_kinematic_study_ends_the_study(tmp_path):
    out = tmp_path / "reproduction"
    study = str(out / "seed-spread.json")       # in ksom_experiment's command line only
    proc = subprocess.Popen([str(RIG), "reproduce", "--only", "ksom-min-norm", "--reuse-models", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        for line in proc.stdout:                  # the min-norm map (trained if not cached, ~5 s) comes first
            if "kinematic study" in line:
                break
        # the study takes ~50 s; it has started once its process is there
        deadline = time.monotonic() + 10
        while not running(study) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert running(study), "ksom_experiment did not start"
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=10)
        deadline = time.monotonic() + 5          # the kernel signals the child when its parent exits
        while running(study) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not running(study), "ksom_experiment outlived the stopped reproduce"
    finally:
        for pid in running(study):
            os.kill(pid, signal.SIGKILL)
        if proc.poll() is None:
            proc.kill()
            proc.wait()
