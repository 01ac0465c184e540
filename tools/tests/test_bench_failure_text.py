"""bench/run_all.py's failure line in RESULTS.md: what failed comes first."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
from run_all import failure_text  # noqa: E402


def test_a_failure_shows_what_failed_before_the_machine_s_stalls():
    output = ("rig: scored line\nrig: FAULT: module 5 not answering for 100 ms\n"
              "rig: during this run " + "the host took 60 ms from vCPU 0; " * 20 + "\n")
    text = failure_text(output)
    assert text.startswith("rig: FAULT: module 5 not answering for 100 ms / rig: during this run the host took")
    assert text.endswith("…") and len(text) < 400
    assert "scored line" not in text
