"""The whole rig in the private namespace, run by the launcher (issue 7 item 8):
powercube7 ksom positioning converges within limits. vertical2 pd-rbf against
pd through the whole rig is not yet in the suite: about one run in four has a
violent joint-2 oscillation burst (speeds 4x the limit) from which it recovers
— issue 7 stays open; the laws themselves are proven in controller_cpp's tests."""
import json
import subprocess

from rigcommon.config import REPO_ROOT

RIG = str(REPO_ROOT / ".venv" / "bin" / "rig")


def run_rig(tmp_path, *args, timeout=300):
    out = tmp_path / "results.json"
    proc = subprocess.run([RIG, "run", "--runs-dir", str(tmp_path / "runs"), "--no-report", "--json", str(out),
                           *args], capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return json.loads(out.read_text()), proc


def test_powercube7_ksom_positioning_converges_within_limits(tmp_path):
    results, proc = run_rig(tmp_path, "--rig", "powercube7", "--law", "ksom", "--task", "positioning")
    (r,) = results
    assert r["task"] == "positioning" and r["rig"] == "powercube7"
    assert r["final_error_px"] <= 0.5, r
    assert r["settle_time_s"] is not None
    assert r["min_joint_limit_margin_rad"] > 0 and r["max_joint_speed_ratio"] <= 1.0
    assert r["rms_error_mm"] is not None and r["max_error_px"] > 20   # it did move from start to goal
    assert "positioning" in proc.stdout and "paper" in proc.stdout


