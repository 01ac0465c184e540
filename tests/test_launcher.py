"""The launcher stops the rest when a process dies, names it and exits non-zero
(issue 7 item 8), and stops everything cleanly on Ctrl-C."""
import json
import os
import signal
import subprocess
import time

from rigcommon.config import REPO_ROOT

RIG = str(REPO_ROOT / ".venv" / "bin" / "rig")


def start_up(tmp_path):
    proc = subprocess.Popen([RIG, "up", "--rig", "powercube7", "--law", "ibvs-global", "--runs-dir", str(tmp_path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines = []
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        lines.append(line)
        if "all processes running" in line or proc.poll() is not None:
            break
    assert "all processes running" in lines[-1], "".join(lines) + proc.stderr.read()
    return proc


def children(pid):
    out = subprocess.run(["ps", "-o", "pid=,args=", "--ppid", str(pid)], capture_output=True, text=True).stdout
    return {int(line.split()[0]): line for line in out.splitlines() if line.strip()}


def test_killing_a_process_stops_the_rest_and_names_it(tmp_path):
    proc = start_up(tmp_path)
    kids = children(proc.pid)
    victim = next(pid for pid, args in kids.items() if "vision_proc" in args)
    os.kill(victim, signal.SIGKILL)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode != 0
    assert "vision_proc died (killed by SIGKILL)" in err
    for pid in kids:                       # every other process was stopped
        assert subprocess.run(["kill", "-0", str(pid)], capture_output=True).returncode != 0
    assert (tmp_path / "latest" / "vision_proc.log").exists()


def test_sigint_stops_everything_cleanly(tmp_path):
    proc = start_up(tmp_path)
    kids = children(proc.pid)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "stopped" in out
    for pid in kids:
        assert subprocess.run(["kill", "-0", str(pid)], capture_output=True).returncode != 0
    meta = (tmp_path / "latest" / "rig.lcmlog.json").read_text()
    assert '"lost"' in meta                 # the logger flushed and summarised


def test_scenario_runs_against_a_rig_that_is_up(tmp_path):
    proc = start_up(tmp_path)
    try:
        out = subprocess.run([RIG, "scenario", "--rig", "powercube7", "--law", "ibvs-global", "--task", "positioning",
                              "--json", str(tmp_path / "results.json")], capture_output=True, text=True, timeout=300)
    finally:
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=60)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    (r,) = json.loads((tmp_path / "results.json").read_text())
    assert r["task"] == "positioning" and r["law"] == "ibvs-global" and r["final_error_px"] <= 0.5, r

