"""The launcher stops the rest when a process dies, names it and exits non-zero
(issue 7 item 8), and stops everything cleanly on Ctrl-C."""
import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from rig_processes import interrupt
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
    if "all processes running" not in lines[-1]:
        err = proc.stderr.read() if proc.poll() is not None else "(still starting after 120 s)"
        interrupt(proc)
        raise AssertionError("".join(lines) + err)
    return proc


def children(pid):
    """pid -> command line of pid's children, from /proc (ps cuts its output at 80
    columns when it is not on a terminal: a clone at a long path loses the program names)."""
    out = {}
    for child in Path(f"/proc/{pid}/task/{pid}/children").read_text().split():
        try:
            out[int(child)] = Path(f"/proc/{child}/cmdline").read_bytes().replace(b"\0", b" ").decode()
        except FileNotFoundError:
            pass
    return out


@pytest.fixture
def rig_up():
    """start_up, and whatever the test does, end what it started."""
    started = []

    def start(runs_dir):
        started.append(start_up(runs_dir))
        return started[-1]
    yield start
    for proc in started:
        interrupt(proc)


def test_killing_a_process_stops_the_rest_and_names_it(tmp_path, rig_up):
    proc = rig_up(tmp_path)
    kids = children(proc.pid)
    victim = next(pid for pid, args in kids.items() if "vision_proc" in args)
    os.kill(victim, signal.SIGKILL)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode != 0
    assert "vision_proc died (killed by SIGKILL)" in err
    for pid in kids:                       # every other process was stopped
        assert subprocess.run(["kill", "-0", str(pid)], capture_output=True).returncode != 0
    assert (tmp_path / "latest" / "vision_proc.log").exists()


def test_sigint_stops_everything_cleanly(tmp_path, rig_up):
    proc = rig_up(tmp_path)
    kids = children(proc.pid)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "stopped" in out
    for pid in kids:
        assert subprocess.run(["kill", "-0", str(pid)], capture_output=True).returncode != 0
    meta = (tmp_path / "latest" / "rig.lcmlog.json").read_text()
    assert '"lost"' in meta                 # the logger flushed and summarised


def while_up(runs_dir, argv, timeout):
    """Run argv while a rig is up (`rig up`); returns its result and the rig's pid."""
    proc = start_up(runs_dir)
    try:
        return subprocess.run(argv, capture_output=True, text=True, timeout=timeout), proc.pid
    finally:
        interrupt(proc)


def test_scenario_runs_against_a_rig_that_is_up(tmp_path):
    out, _ = while_up(tmp_path, [RIG, "scenario", "--rig", "powercube7", "--law", "ibvs-global", "--task", "positioning",
                                 "--json", str(tmp_path / "results.json")], timeout=300)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    (r,) = json.loads((tmp_path / "results.json").read_text())
    assert r["task"] == "positioning" and r["law"] == "ibvs-global" and r["final_error_px"] <= 0.5, r


def test_scenario_stops_and_fails_when_the_bridge_is_in_fault(tmp_path, rig_up):
    proc = rig_up(tmp_path)
    sim = next(pid for pid, args in children(proc.pid).items() if "sim_arm" in args)
    os.kill(sim, signal.SIGSTOP)          # the modules fall silent: the bridge FAULTs after module_timeout_s
    time.sleep(0.5)
    os.kill(sim, signal.SIGCONT)
    out = subprocess.run([RIG, "scenario", "--rig", "powercube7", "--law", "ibvs-global", "--task", "all",
                          "--json", str(tmp_path / "results.json")], capture_output=True, text=True, timeout=120)
    assert out.returncode == 1, out.stdout[-2000:] + out.stderr[-2000:]
    assert "arm_bridge: FAULT" in out.stderr and "stopped after 0 of 3 task(s)" in out.stderr, out.stderr
    assert json.loads((tmp_path / "results.json").read_text()) == []


def test_a_second_rig_on_the_machine_is_refused_while_the_first_runs(tmp_path):
    second, first_pid = while_up(tmp_path / "first", [RIG, "run", "--rig", "powercube7", "--law", "ibvs-global",
                                                      "--task", "positioning", "--runs-dir", str(tmp_path / "second")],
                                 timeout=120)
    assert second.returncode == 2, second.stdout[-2000:] + second.stderr[-2000:]
    assert f"another rig is running on this machine (pid {first_pid}, run folder" in second.stderr, second.stderr
    assert not (tmp_path / "second").exists()          # refused before anything was started or written


def test_the_machine_lock_dies_with_its_holder(tmp_path):
    """flock(2): a launcher killed by SIGKILL leaves no stale lock behind."""
    lock = tmp_path / "rig.lock"
    env = dict(os.environ, RIG_MACHINE_LOCK=str(lock))
    holder = subprocess.Popen([str(REPO_ROOT / ".venv" / "bin" / "python"), "-c",
                               "import time; from rigtools.orchestration.machine_lock import MachineLock\n"
                               "MachineLock().acquire(); print('held', flush=True); time.sleep(600)"],
                              env=env, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        refused = subprocess.run([RIG, "run", "--rig", "powercube7", "--law", "ibvs-global", "--task", "positioning",
                                  "--runs-dir", str(tmp_path / "runs")], env=env, capture_output=True, text=True,
                                 timeout=120)
        assert refused.returncode == 2 and f"(pid {holder.pid}, since " in refused.stderr, refused.stderr
    finally:
        holder.kill()
        holder.wait()
    from rigtools.orchestration.machine_lock import MachineLock
    again = MachineLock(lock)
    again.acquire()                        # would raise ConfigError if the dead holder still held it
    again.release()
