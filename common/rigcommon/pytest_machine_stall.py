"""pytest plugin: a test that fails while the machine itself stopped a vCPU
(rigcommon.machine_stall: the host took it for 50 ms or more, or the kernel
held every real-time thread on it for 30 ms or more) runs once more, and the
summary says which and why. On this VM class both happen now and then, no
process inside the guest can prevent either, and both trip the emulated
modules' 60 ms watchdog as they would real modules'. A failure without such a
stall, or a second failure, stands. The `machine_stalls` fixture lets a test
attribute one fault to a stall itself, at the time it happened. RIG_PROC_STAT
names another file to read the steal counters from, without the probes (this
plugin's own test)."""
from __future__ import annotations

import os
import time

import pytest
from _pytest.runner import runtestprotocol

from .machine_stall import HELD, StallWatch, StallWatchThread, read_steal

_WATCH: list[StallWatchThread] = []
_RERUNS: list[tuple[str, list[str]]] = []     # (test, what stopped the machine during its failed run)


def pytest_sessionstart(session):
    stat = os.environ.get("RIG_PROC_STAT")
    if stat is None and os.path.exists("/proc/stat"):
        thread = StallWatchThread()
    elif stat is not None and os.path.exists(stat):
        thread = StallWatchThread(watch=StallWatch(read=lambda: read_steal(stat)), probes=False)
    else:
        return
    thread.start()
    _WATCH.append(thread)


@pytest.fixture
def machine_stalls():
    """between(start, end) -> the stalls this session's watch saw overlapping
    [start, end] (wall clock, time.time()); [] where nothing watches. For a test
    that must tell a fault the machine caused from one the rig caused."""
    def between(start: float, end: float):
        return _WATCH[0].watch.between(start, end) if _WATCH else []
    return between


@pytest.hookimpl(tryfirst=True)
def pytest_sessionfinish(session, exitstatus):
    for thread in _WATCH:          # before the root conftest looks for processes left running
        thread.stop()


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_protocol(item, nextitem):
    item.ihook.pytest_runtest_logstart(nodeid=item.nodeid, location=item.location)
    start = time.time()
    reports = runtestprotocol(item, nextitem=nextitem, log=False)
    stalls = _WATCH[0].watch.between(start, time.time()) if _WATCH else []
    if stalls and any(r.failed for r in reports):
        for r in reports:
            if r.failed:
                r.outcome = "rerun"
            item.ihook.pytest_runtest_logreport(report=r)
        _RERUNS.append((item.nodeid, [s.describe() for s in stalls]))
        item._initrequest()
        _forget_failed_fixtures(item)
        reports = runtestprotocol(item, nextitem=nextitem, log=False)
    for r in reports:
        item.ihook.pytest_runtest_logreport(report=r)
    item.ihook.pytest_runtest_logfinish(nodeid=item.nodeid, location=item.location)
    return True


def _forget_failed_fixtures(item) -> None:
    """pytest keeps a wider-scoped fixture's failed set-up (a session's rig that
    faulted while the host took a vCPU) and raises it again for every later test:
    forgotten before the run again, so that it is set up anew."""
    for fixturedefs in item._fixtureinfo.name2fixturedefs.values():
        for fixturedef in fixturedefs:
            cached = fixturedef.cached_result
            if cached is not None and cached[2] is not None:
                fixturedef.finish(item._request)      # its finalizers, as at its scope's end


def pytest_report_teststatus(report):
    if report.outcome == "rerun":
        return "rerun", "R", ("RERUN", {"yellow": True})


def pytest_terminal_summary(terminalreporter):
    if _RERUNS:
        terminalreporter.section("run again: failed while the machine stopped a vCPU")
        for nodeid, stalls in _RERUNS:
            terminalreporter.line(f"{nodeid}: {'; '.join(stalls)}")
    stalls = _WATCH[0].watch.stalls if _WATCH else []
    if stalls:
        held = [s for s in stalls if s.kind == HELD]
        terminalreporter.line(
            f"machine stalls in this session: the host took a vCPU {len(stalls) - len(held)} times, the kernel held "
            f"a vCPU's real-time threads {len(held)} times (worst {1e3 * max(s.seconds for s in stalls):.0f} ms)")
