"""The pytest plugin runs a failed test once more only when the machine stopped
a vCPU during it (here: the host took it), and says so; a failure without a
stall stands; a session fixture whose set-up failed during a stall is set up
again for the rerun. An inner pytest
session whose steal counters come from a file the inner test writes."""

INNER = '''
import os, pathlib, time

import pytest

STAT = pathlib.Path(os.environ["RIG_PROC_STAT"])


def steal(ticks):
    STAT.write_text(f"cpu  0 0 0 0 0 0 0 {ticks} 0 0\\ncpu0 0 0 0 0 0 0 0 {ticks} 0 0\\n")


def test_fails_once_while_the_host_takes_a_vcpu():
    ran = STAT.with_suffix(".ran")
    if not ran.exists():
        ran.write_text("once")
        steal(10)                       # 10 ticks: 100 ms stolen from vCPU 0
        time.sleep(0.3)
        assert False, "the watchdog tripped"


def test_fails_without_a_stall():
    time.sleep(0.3)
    assert False, "a real failure"


@pytest.fixture(scope="session")
def rig():
    ran = STAT.with_suffix(".rig")
    if not ran.exists():
        ran.write_text("once")
        steal(20)                       # 10 ticks more: another 100 ms stolen
        time.sleep(0.3)
        raise AssertionError("the rig faulted while it started")
    return "running"


def test_a_session_fixture_that_failed_during_a_stall_is_set_up_again(rig):
    assert rig == "running"


def test_a_later_test_gets_it_too(rig):
    assert rig == "running"
'''


def test_a_failure_during_a_host_stall_runs_again_and_others_stand(pytester, monkeypatch):
    stat = pytester.path / "stat"
    stat.write_text("cpu  0 0 0 0 0 0 0 0 0 0\ncpu0 0 0 0 0 0 0 0 0 0 0\n")
    monkeypatch.setenv("RIG_PROC_STAT", str(stat))
    pytester.makepyfile(test_inner=INNER)
    result = pytester.runpytest_subprocess("-p", "rigcommon.pytest_machine_stall")
    outcomes = result.parseoutcomes()
    # the session fixture's failed set-up is forgotten before its test runs again (pytest would
    # raise the cached failure again, for that test and every later one)
    assert (outcomes.get("passed"), outcomes.get("failed"), outcomes.get("rerun"), outcomes.get("errors")) \
        == (3, 1, 2, None), result.stdout.str()
    result.stdout.fnmatch_lines(["*run again: failed while the machine stopped a vCPU*",
                                 "*test_fails_once_while_the_host_takes_a_vcpu: the host took 100 ms from vCPU 0*"])
    assert "test_fails_without_a_stall" in result.stdout.str()
