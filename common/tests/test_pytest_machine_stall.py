"""The pytest plugin runs a failed test once more only when the machine stopped
a vCPU during it (here: the host took it), and says so; a failure without a
stall stands. An inner pytest
session whose steal counters come from a file the inner test writes."""

INNER = '''
import os, pathlib, time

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
'''


def test_a_failure_during_a_host_stall_runs_again_and_others_stand(pytester, monkeypatch):
    stat = pytester.path / "stat"
    stat.write_text("cpu  0 0 0 0 0 0 0 0 0 0\ncpu0 0 0 0 0 0 0 0 0 0 0\n")
    monkeypatch.setenv("RIG_PROC_STAT", str(stat))
    pytester.makepyfile(test_inner=INNER)
    result = pytester.runpytest_subprocess("-p", "rigcommon.pytest_machine_stall")
    outcomes = result.parseoutcomes()
    assert (outcomes.get("passed"), outcomes.get("failed"), outcomes.get("rerun")) == (1, 1, 1), result.stdout.str()
    result.stdout.fnmatch_lines(["*run again: failed while the machine stopped a vCPU*",
                                 "*test_fails_once_while_the_host_takes_a_vcpu: the host took 100 ms from vCPU 0*"])
    assert "test_fails_without_a_stall" in result.stdout.str()
