"""Real-time scheduling of the rig's processes (config/realtime.yaml).

The launcher starts a listed process as `chrt -f PRIORITY ...`, so every
thread it creates inherits SCHED_FIFO; a process lowers what must not run
at that priority (the simulator's render worker) and raises what must run
above it (the simulator's CAN thread, where the bus needs a thread of its own). The processes listed under
`after_start_up` start SCHED_OTHER instead, with RIG_REALTIME=1 in their
environment, and raise themselves (`enter`) once their start-up is done:
seconds of imports and model loading at FIFO priority would fill a CPU's
real-time budget, and the kernel then stops every FIFO thread on that CPU,
the highest included, for up to 50 ms (measured here: a FIFO 95 thread
waited 41-51 ms while two FIFO 10 loops filled both CPUs). Without the privilege (not root, no
RLIMIT_RTPRIO) everything runs at normal priority and the launcher says so
once; `available()` tells which, `snapshot(pid)` what each thread got.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import os
import threading
from pathlib import Path

from .config import ConfigError, config_dir, load_yaml

MCL_CURRENT, MCL_FUTURE = 1, 2
ENV = "RIG_REALTIME"      # set by the launcher for a process that raises itself (`enter`)
POLICY_NAMES = {os.SCHED_OTHER: "SCHED_OTHER", os.SCHED_FIFO: "SCHED_FIFO", os.SCHED_RR: "SCHED_RR",
                getattr(os, "SCHED_BATCH", 3): "SCHED_BATCH", getattr(os, "SCHED_IDLE", 5): "SCHED_IDLE"}


def settings() -> dict:
    data = load_yaml(config_dir() / "realtime.yaml")
    prio = data.get("fifo_priority") or {}
    lo, hi = os.sched_get_priority_min(os.SCHED_FIFO), os.sched_get_priority_max(os.SCHED_FIFO)
    for name, p in prio.items():
        if not isinstance(p, int) or not lo <= p < hi:    # < hi: a thread may be raised by one
            raise ConfigError(f"config/realtime.yaml: fifo_priority.{name} must be an integer in {lo}..{hi - 1}")
    after = list(data.get("after_start_up") or [])
    for name in after:
        if name not in prio:
            raise ConfigError(f"config/realtime.yaml: after_start_up names {name}, which has no fifo_priority")
    return {"fifo_priority": dict(prio), "after_start_up": after,
            "lock_memory": bool(data.get("lock_memory", False))}


def priority_of(name: str) -> int | None:
    return settings()["fifo_priority"].get(name)


def available() -> tuple[bool, str]:
    """Whether this process may start SCHED_FIFO children (tried on itself, then undone)."""
    before = os.sched_getscheduler(0), os.sched_getparam(0).sched_priority
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
    except PermissionError:
        return False, "no permission for SCHED_FIFO (needs root, CAP_SYS_NICE or an RLIMIT_RTPRIO)"
    except OSError as exc:
        return False, f"SCHED_FIFO refused: {exc}"
    os.sched_setscheduler(0, before[0], os.sched_param(before[1]))
    return True, "SCHED_FIFO available"


def command(name: str, argv: list[str], enabled: bool) -> list[str]:
    """argv, started at the configured FIFO priority when enabled and listed (or,
    for an `after_start_up` process, told to raise itself when it is ready)."""
    prio = priority_of(name) if enabled else None
    if prio is None:
        return list(argv)
    if name in settings()["after_start_up"]:
        return ["env", f"{ENV}=1", *argv]
    return ["chrt", "-f", str(prio), *argv]


def program_argv(argv: list[str]) -> list[str]:
    """What `command` put in front taken off again: the argv the program runs
    with once `chrt` or `env` has exec'd it."""
    if argv[:2] == ["chrt", "-f"]:
        return argv[3:]
    if argv[:2] == ["env", f"{ENV}=1"]:
        return argv[2:]
    return list(argv)


def wanted() -> bool:
    """Whether the launcher asked this process (or its parent) to raise itself."""
    return os.environ.get(ENV) == "1"


def enter(name: str) -> bool:
    """Start-up done: this thread (and what it starts from now on) at `name`'s FIFO
    priority, memory locked; a no-op unless the launcher asked for it."""
    if not (wanted() and raise_thread(0, name)):     # 0: the calling thread
        return False
    lock_memory()
    return True


def raise_self(name: str) -> bool:
    """This process at its configured FIFO priority; what it forks starts SCHED_OTHER."""
    prio = priority_of(name)
    if prio is None:
        return False
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO | os.SCHED_RESET_ON_FORK, os.sched_param(prio))
    except OSError:
        return False
    return True


def raise_thread(tid: int, name: str) -> bool:
    """One thread (a process's main thread: its pid) to `name`'s priority, where allowed;
    threads it has already started keep theirs."""
    prio = priority_of(name)
    if prio is None:
        return False
    try:
        os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(prio))
    except OSError:
        return False
    return True


def raise_threads_of(pid: int, name: str, skip: str) -> list[int]:
    """Every thread of process `pid` except those named `skip` (/proc/PID/task/TID/comm) to
    `name`'s priority, where allowed; returns the threads raised."""
    raised = []
    for task in sorted(Path(f"/proc/{pid}/task").iterdir()):
        try:
            if (task / "comm").read_text().strip() != skip and raise_thread(int(task.name), name):
                raised.append(int(task.name))
        except OSError:         # the thread ended meanwhile
            continue
    return raised


def lower_self() -> None:
    """Back to SCHED_OTHER (the launcher, once the rig has stopped: reports are not real-time)."""
    if os.sched_getscheduler(0) != os.SCHED_OTHER:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def is_fifo() -> bool:
    return os.sched_getscheduler(0) in (os.SCHED_FIFO, os.SCHED_RR)


def raise_this_thread(name: str) -> bool:
    """A thread of a FIFO process at `name`'s own priority (the simulator's CAN service)."""
    return is_fifo() and raise_thread(threading.get_native_id(), name)


def become(name: str) -> None:
    """A child of a real-time process (the render worker) takes its own configured
    priority, every thread it has so far included; SCHED_OTHER when unlisted."""
    if not (is_fifo() or wanted()):
        return
    prio = priority_of(name)
    policy, param = (os.SCHED_FIFO, os.sched_param(prio)) if prio else (os.SCHED_OTHER, os.sched_param(0))
    for task in Path("/proc/self/task").iterdir():
        try:
            os.sched_setscheduler(int(task.name), policy, param)
        except OSError:
            pass


def lock_memory() -> bool:
    """mlockall(MCL_CURRENT | MCL_FUTURE) when configured and this process is FIFO."""
    if not (is_fifo() and settings()["lock_memory"]):
        return False
    libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
    return libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0


def snapshot(pid: int) -> list[dict]:
    """Every thread of `pid`: name, policy, priority, nice (what it actually got)."""
    out = []
    for task in sorted(Path(f"/proc/{pid}/task").glob("*"), key=lambda p: int(p.name)):
        tid = int(task.name)
        try:
            policy = os.sched_getscheduler(tid)
            prio = os.sched_getparam(tid).sched_priority
            comm = (task / "comm").read_text().strip()
            nice = int((task / "stat").read_text().rsplit(")", 1)[1].split()[16])
        except (OSError, ValueError, IndexError):
            continue
        out.append({"tid": tid, "thread": comm, "policy": POLICY_NAMES.get(policy, str(policy)),
                    "priority": prio, "nice": nice})
    return out
