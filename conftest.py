"""Every test runs inside the private network namespace (tools/isolate), and
nothing a test starts outlives the session: a process left in the namespace
(a recorder of a failed case, a rig process) would publish into every later
test on the same bus and eat CPU, so one failure would cascade into the next.

A test that fails while the machine itself stopped a vCPU runs once more
(rigcommon.pytest_machine_stall)."""
import os
import signal
import time
from pathlib import Path

import pytest

from rigcommon.netns import isolation_problem

pytest_plugins = ["rigcommon.pytest_machine_stall", "pytester"]


_ALREADY_THERE: set[int] = set()


def pytest_sessionstart(session):
    problem = isolation_problem()
    if problem:
        pytest.exit(f"pytest: {problem}; run the tests through tools/isolate "
                    "(`make test`, or `tools/isolate .venv/bin/python -m pytest ...`).", returncode=3)
    _ALREADY_THERE.update(processes_in_namespace())   # the caller's own (a pipe's `tail`, a load generator)


def _ancestors(pid: int) -> set[int]:
    out = set()
    while pid > 1:
        out.add(pid)
        try:
            pid = int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            break
    return out


def leftover_processes() -> dict[int, str]:
    """Processes the tests started that are still running."""
    return {pid: cmd for pid, cmd in processes_in_namespace().items() if pid not in _ALREADY_THERE}


def processes_in_namespace() -> dict[int, str]:
    """Processes in this (private) network namespace that are not pytest or its ancestors."""
    if os.environ.get("RIG_NETNS") == "host":     # the namespace is the machine's: not ours to judge
        return {}
    ours = os.readlink("/proc/self/ns/net")
    keep = _ancestors(os.getpid())
    found = {}
    for proc in Path("/proc").glob("[0-9]*"):
        pid = int(proc.name)
        if pid in keep:
            continue
        try:
            if os.readlink(proc / "ns" / "net") != ours:
                continue
            cmd = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace").strip()
            state = (proc / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z" and cmd:
            found[pid] = cmd
    return found


def pytest_sessionfinish(session, exitstatus):
    left = {}
    for _ in range(20):           # processes being stopped right now get 2 s to go
        left = leftover_processes()
        if not left:
            return
        time.sleep(0.1)
    print("\n\nconftest: processes started by the tests are still running after the session:")
    for pid, cmd in sorted(left.items()):
        print(f"  {pid}: {cmd[:200]}")
        try:
            os.kill(pid, signal.SIGKILL)   # ours: they live in this session's private namespace
        except ProcessLookupError:
            pass
    session.exitstatus = pytest.ExitCode.TESTS_FAILED
