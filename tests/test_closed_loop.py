"""The whole rig in the private namespace, run by the launcher (issue 7 item 8):
powercube7 ksom positioning converges within limits; vertical2 pd-rbf follows
a square wave with a smaller steady-state error than pd, within limits."""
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
    # the table names the law and options the controller itself said it runs (controller --check)
    assert r["law_detail"].startswith("law ksom (Kp ") and f"  controller: {r['law_detail']}" in proc.stdout, r




def test_a_task_file_runs_its_own_tasks_in_order(tmp_path):
    tasks = tmp_path / "tasks.yaml"
    tasks.write_text("tasks:\n"
                     "  - {name: short-line, task: line, from: [0.0, 0.6, 0.1], to: [0.06, 0.6, 0.1]}\n"
                     "  - {name: nearby, task: positioning, start: [0.06, 0.6, 0.1], goal: [0.0, 0.65, 0.15]}\n")
    results, proc = run_rig(tmp_path, "--rig", "powercube7", "--law", "ibvs-global", "--tasks", str(tasks))
    line, pos = results
    assert line["task"] == "short-line" and pos["task"] == "nearby", results
    assert line["rms_error_mm"] is not None and pos["final_error_px"] <= 0.5, results
    assert line["approach"]["reached"] and pos["approach"]["reached"], results
    assert "short-line" in proc.stdout and "nearby" in proc.stdout


def test_a_task_file_with_task_points_on_the_command_line_is_refused(tmp_path):
    tasks = tmp_path / "tasks.yaml"
    tasks.write_text("tasks:\n  - {name: a, task: line, from: [0.0, 0.6, 0.1], to: [0.06, 0.6, 0.1]}\n")
    proc = subprocess.run([RIG, "run", "--runs-dir", str(tmp_path / "runs"), "--tasks", str(tasks), "--task", "line"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "--tasks FILE lists the tasks" in proc.stderr, proc.stdout + proc.stderr
    assert not (tmp_path / "runs").exists()        # refused before anything started


def test_vertical2_rbf_compensation_beats_pd(tmp_path):
    steady = {}
    for law in ("pd-rbf", "pd"):
        (r,), _ = run_rig(tmp_path / law, "--rig", "vertical2", "--law", law, "--task", "square-y", "--duration", "14")
        assert r["min_joint_limit_margin_rad"] > 0 and r["max_joint_speed_ratio"] <= 1.0, r
        assert r["rise_time_s"] is not None or law == "pd", r
        steady[law] = r["steady_state_error_px"]
    # Gravity leaves pd tens of pixels short (33 px measured); the RBF term removes most of it (4 px).
    assert steady["pd"] > 15 and steady["pd-rbf"] < 0.5 * steady["pd"], steady
