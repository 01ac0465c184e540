"""docs/FAULTS.md says which case passed only when run again after a host stall
(rigcommon.pytest_machine_stall), and a failed phase stays a failure."""
import json

from rigtools.faults import read_outcomes, report


def test_a_case_run_again_after_a_host_stall_says_so(tmp_path):
    log = tmp_path / "outcomes.jsonl"
    lines = [("t::again", "call", "rerun"), ("t::again", "call", "passed"), ("t::once", "call", "passed"),
             ("t::broken", "setup", "failed"), ("t::broken", "call", "passed")]
    log.write_text("".join(json.dumps({"test": t, "when": w, "outcome": o}) + "\n" for t, w, o in lines))
    outcomes = read_outcomes(log)
    assert outcomes == {"t::again": "passed on the second run", "t::once": "passed", "t::broken": "failed"}
    rows = [{"case": c, "injected": "i", "behaviour": "b", "figure": "f", "passed": True, "test": t}
            for c, t in (("again", "t::again"), ("once", "t::once"), ("broken", "t::broken"))]
    text = report(rows, outcomes, ["rig", "faults"], 1.0, 0)
    assert "| again | i | b | f | pass (on the second run: the first failed while the machine stopped a vCPU) |" in text
    assert "| once | i | b | f | pass |" in text
    assert "| broken | i | b | f | fail (test failed) |" in text
