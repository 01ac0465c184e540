"""pytest plugin: a test that fails while the host held one of the machine's
vCPUs for 50 ms or more (rigcommon.host_steal, the steal counters of
/proc/stat) runs once more, and the summary says which and why. On this VM
class the host takes a whole 100 ms now and then, which no process inside the
guest can prevent and which trips the emulated modules' 60 ms watchdog as it
would real modules'. A failure without such a stall, or a second failure,
stands. RIG_PROC_STAT names another file to read the counters from (this
plugin's own test)."""
from __future__ import annotations

import os
import time

import pytest
from _pytest.runner import runtestprotocol

from .host_steal import StealWatch, StealWatchThread, read_steal

_STEAL: list[StealWatchThread] = []
_RERUNS: list[tuple[str, list[str]]] = []     # (test, what the host took during its failed run)


def pytest_sessionstart(session):
    stat = os.environ.get("RIG_PROC_STAT", "/proc/stat")
    if os.path.exists(stat):
        thread = StealWatchThread(watch=StealWatch(read=lambda: read_steal(stat)))
        thread.start()
        _STEAL.append(thread)


def pytest_sessionfinish(session, exitstatus):
    for thread in _STEAL:
        thread.stop()


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_protocol(item, nextitem):
    item.ihook.pytest_runtest_logstart(nodeid=item.nodeid, location=item.location)
    start = time.time()
    reports = runtestprotocol(item, nextitem=nextitem, log=False)
    stalls = _STEAL[0].watch.between(start, time.time()) if _STEAL else []
    if stalls and any(r.failed for r in reports):
        for r in reports:
            if r.failed:
                r.outcome = "rerun"
            item.ihook.pytest_runtest_logreport(report=r)
        _RERUNS.append((item.nodeid, [b.describe() for b in stalls]))
        item._initrequest()
        reports = runtestprotocol(item, nextitem=nextitem, log=False)
    for r in reports:
        item.ihook.pytest_runtest_logreport(report=r)
    item.ihook.pytest_runtest_logfinish(nodeid=item.nodeid, location=item.location)
    return True


def pytest_report_teststatus(report):
    if report.outcome == "rerun":
        return "rerun", "R", ("RERUN", {"yellow": True})


def pytest_terminal_summary(terminalreporter):
    if _RERUNS:
        terminalreporter.section("run again: failed while the host held a vCPU")
        for nodeid, stalls in _RERUNS:
            terminalreporter.line(f"{nodeid}: {'; '.join(stalls)}")
    bursts = _STEAL[0].watch.bursts if _STEAL else []
    if bursts:
        terminalreporter.line(f"host steal: the host held a vCPU for 50 ms or more {len(bursts)} times in this "
                              f"session (worst {1e3 * max(b.stolen_s for b in bursts):.0f} ms)")


