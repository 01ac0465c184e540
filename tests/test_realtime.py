"""Real-time scheduling as config/realtime.yaml sets it (rigcommon.realtime):
listed processes start SCHED_FIFO at their priority, a FIFO parent's children
start SCHED_OTHER unless listed, the render worker takes its own priority, and
without the privilege everything runs at normal priority, said once."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from rigcommon import realtime
from rigcommon.config import REPO_ROOT

PY = sys.executable
needs_fifo = pytest.mark.skipif(not realtime.available()[0], reason="SCHED_FIFO not permitted here")


def run_py(code: str, argv_prefix=()) -> str:
    out = subprocess.run([*argv_prefix, PY, "-c", code], capture_output=True, text=True, timeout=30,
                         cwd=REPO_ROOT)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_command_wraps_only_listed_processes():
    prio = realtime.settings()["fifo_priority"]
    assert realtime.command("controller", ["x"], True) == ["chrt", "-f", str(prio["controller"]), "x"]
    assert realtime.command("ksom_train", ["x"], True) == ["x"]
    assert realtime.command("controller", ["x"], False) == ["x"]
    # the Python loops raise themselves once started (their start-up would fill the RT budget)
    assert realtime.command("arm_bridge", ["x"], True) == ["env", f"{realtime.ENV}=1", "x"]
    assert realtime.command("arm_bridge", ["x"], False) == ["x"]
    for name in ("controller", "arm_bridge", "ksom_train"):     # what the program runs as, once exec'd
        assert realtime.program_argv(realtime.command(name, ["x", "-y"], True)) == ["x", "-y"]
    # the hardware stand-in above the driver, the driver above the per-frame work
    assert prio["sim_arm_can"] > prio["arm_bridge"] > prio["sim_arm"] > prio["controller"] > prio["rig"] \
        > prio["sim_arm_render"]
    assert "logger" not in prio and prio["sim_arm_render"] > prio["logger_receive"]


@needs_fifo
def test_a_listed_process_and_every_thread_it_starts_run_fifo():
    code = ("import threading, time, json, os; from rigcommon import realtime; "
            "t = threading.Thread(target=time.sleep, args=(0.5,)); t.start(); "
            "print(json.dumps(realtime.snapshot(os.getpid())))")
    import json
    threads = json.loads(run_py(code, realtime.command("controller", [], True)))
    assert len(threads) == 2
    want = realtime.priority_of("controller")
    assert all(t["policy"] == "SCHED_FIFO" and t["priority"] == want for t in threads), threads


@needs_fifo
def test_children_of_the_launcher_start_normal_and_the_render_worker_takes_its_own():
    code = ("import os, subprocess, sys; from rigcommon import realtime; "
            "assert realtime.raise_self('rig'); "
            "child = subprocess.run([sys.executable, '-c', 'import os; print(os.sched_getscheduler(0))'], "
            "capture_output=True, text=True).stdout.strip(); "
            "print(os.sched_getscheduler(0) & ~os.SCHED_RESET_ON_FORK, child)")
    parent, child = run_py(code).split()
    assert int(parent) == os.SCHED_FIFO and int(child) == os.SCHED_OTHER
    code = ("import os; from rigcommon import realtime; realtime.become('sim_arm_render'); "
            "print(os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)")
    # its parent, sim_arm, starts SCHED_OTHER and tells it by the environment
    policy, prio = run_py(code, realtime.command("sim_arm", [], True)).split()
    assert int(policy) == os.SCHED_FIFO and int(prio) == realtime.priority_of("sim_arm_render")


@needs_fifo
def test_a_process_raised_after_start_up_starts_normal_and_enters_fifo_with_its_threads():
    code = ("import os, threading, time; from rigcommon import realtime; "
            "before = os.sched_getscheduler(0); entered = realtime.enter('sim_arm'); "
            "t = threading.Thread(target=lambda: print(os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)); "
            "t.start(); t.join(); print(before, entered)")
    inner, outer = run_py(code, realtime.command("sim_arm", [], True)).splitlines()
    before, entered = outer.split()[:2]
    assert int(before) == os.SCHED_OTHER and entered == "True"
    assert inner.split() == [str(os.SCHED_FIFO), str(realtime.priority_of("sim_arm"))]
    # without the launcher's word, enter() leaves a hand-started process alone
    assert run_py("from rigcommon import realtime; print(realtime.enter('sim_arm'))") == "False"


def test_after_start_up_names_must_have_a_priority(tmp_path, monkeypatch):
    (tmp_path / "realtime.yaml").write_text("fifo_priority:\n  arm_bridge: 80\nafter_start_up: [sim_arm]\n")
    monkeypatch.setenv("RIG_CONFIG_DIR", str(tmp_path))
    with pytest.raises(realtime.ConfigError, match="after_start_up"):
        realtime.settings()


@pytest.mark.skipif(os.getuid() != 0 or shutil.which("setpriv") is None, reason="needs root to drop to nobody")
def test_without_the_privilege_it_says_why():
    code = "from rigcommon import realtime; ok, why = realtime.available(); print(ok, '|', why)"
    # Root without CAP_SYS_NICE and with RLIMIT_RTPRIO 0: no SCHED_FIFO. (Not another uid: a
    # clone under `mktemp -d` (mode 0700) is unreadable to it, and the test would fail on imports.)
    out = run_py(code, ["setpriv", "--inh-caps=-all", "--bounding-set=-sys_nice", "prlimit", "--rtprio=0"])
    ok, why = out.split("|")
    assert ok.strip() == "False" and "SCHED_FIFO" in why


def test_priorities_out_of_range_are_refused(tmp_path, monkeypatch):
    (tmp_path / "realtime.yaml").write_text("fifo_priority:\n  arm_bridge: 99\n")
    monkeypatch.setenv("RIG_CONFIG_DIR", str(tmp_path))
    with pytest.raises(realtime.ConfigError, match="fifo_priority.arm_bridge"):
        realtime.settings()


@needs_fifo
def test_rig_log_raises_the_loggers_receiving_threads_and_not_its_writer(tmp_path):
    """`rig log` gives rig_logger's receiving threads their FIFO priority: its main thread and
    liblcm's read thread, which empties the socket (left SCHED_OTHER until 2026-12-25); the
    writer thread (`rig_log_writer`) stays SCHED_OTHER with its nicer value."""
    import json
    import signal
    import time
    proc = subprocess.Popen([str(REPO_ROOT / ".venv" / "bin" / "rig"), "log", "-o", str(tmp_path / "x.lcmlog.zst")],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 20
        threads = []
        while time.monotonic() < deadline:
            children = [int(p) for p in (Path(f"/proc/{proc.pid}/task/{proc.pid}/children").read_text().split())]
            threads = realtime.snapshot(children[0]) if children else []
            if sum(t["policy"] == "SCHED_FIFO" for t in threads) >= 2:
                break
            time.sleep(0.1)
        fifo = [t for t in threads if t["policy"] == "SCHED_FIFO"]
        assert len(fifo) == 2 and all(t["priority"] == realtime.priority_of("logger_receive") for t in fifo), threads
        assert all(t["thread"] == "rig_logger" for t in fifo), threads
        writer = [t for t in threads if t["thread"] == "rig_log_writer"]
        assert len(writer) == 1 and writer[0]["policy"] == "SCHED_OTHER", threads
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=20)
