"""rig reproduce's table of the random tasks: values by task name, verdicts against the paper's bounds."""
import json

from rigtools.scoring.reproduce_report import random_tasks_table


def entry(label, results):
    return {"label": label, "results": [{"task": t, **r} for t, r in results.items()]}


def test_random_tasks_table_judges_each_map_against_its_own_bounds(tmp_path):
    tasks = tmp_path / "random-tasks.json"
    tasks.write_text(json.dumps({"tasks": [
        {"name": "rline1", "task": "line", "from": [0.1, 0.4, 0.0], "to": [0.0, 0.5, 0.2]},
        {"name": "rpos1", "task": "positioning", "start": [0.2, 0.4, 0.1], "goal": [0.2, 0.7, 0.1]}]}))
    entries = {
        # 0.9 mm is beyond the min-norm map's 0.7 mm but inside the weighted map's 1.3 mm
        "random-ksom-min-norm": entry("random-ksom-min-norm", {"rline1": {"rms_error_mm": 0.9},
                                                               "rpos1": {"final_error_px": 0.01, "approach": {
                                                                   "reached": False, "seconds": 20.1,
                                                                   "error_px": None,
                                                                   "unseen": ["left camera: no target"]}}}),
        "random-ksom-weighted": entry("random-ksom-weighted", {"rline1": {"rms_error_mm": 0.9},
                                                               "rpos1": {"final_error_px": 0.02}}),
        "random-ibvs-global-ff": entry("random-ibvs-global-ff", {"rline1": {"rms_error_mm": 0.2}}),
    }
    rows = random_tasks_table(entries, tasks)
    line = next(r for r in rows if r.startswith("| rline1 "))
    assert "(0.100, 0.400, 0.000) → (0.000, 0.500, 0.200)" in line and "| 0.900 | 0.900 | 0.200 |" in line
    pos = next(r for r in rows if r.startswith("| rpos1 "))
    assert pos.endswith("| 0.010 | 0.020 | — |")
    verdicts = next(r for r in rows if r.startswith("| all "))
    assert verdicts.endswith("| **missed** | met | (reference) |"), verdicts
    assert "min-norm: line ≤ 0.7 mm" in verdicts and "weighted: line ≤ 1.3 mm" in verdicts
    assert rows[-1] == ("Approach timed out (scored from wherever the arm was, not from the task's start): "
                        "rpos1 in random-ksom-min-norm (no features after 20 s; left camera: no target).")


def test_no_random_runs_no_table(tmp_path):
    assert random_tasks_table({}, tmp_path / "random-tasks.json") == []


def test_a_window_that_was_not_real_time_is_marked_and_not_judged(tmp_path):
    from rigtools.scoring.reproduce import not_real_time
    from rigtools.scoring.reproduce_report import cell, goals_table, invalid_windows
    late = {"valid": False, "invalid_reasons": ["the host took a vCPU 154x (up to 110 ms)"]}
    entries = {
        "ksom-min-norm": {**entry("ksom-min-norm", {"line": {"rms_error_mm": 0.25},
                                                    "ellipse": {"rms_error_mm": 0.97, "timing": late}}),
                          "rig": "powercube7"},
        "ksom-paper-min-norm": {**entry("ksom-paper-min-norm", {"ellipse": {"rms_error_mm": 7.2}}),
                                "rig": "powercube7"},
    }
    assert cell(entries["ksom-min-norm"], "ellipse", "rms_error_mm") == "0.970 ‡"
    assert cell(entries["ksom-min-norm"], "line", "rms_error_mm") == "0.250"
    rows = goals_table(entries, {}, {"positioning": "", "tracking": "why"})
    ellipse = next(r for r in rows if r.startswith("| ellipse r.m.s. ≤ 0.68 mm"))
    assert "not judged: a window not real-time ‡" in ellipse and "missed" not in ellipse, ellipse
    line = next(r for r in rows if r.startswith("| line r.m.s. ≤ 0.7 mm"))
    assert "0.250 (ksom-min-norm)" in line and "met" in line
    note = invalid_windows(entries)
    assert note and "ksom-min-norm / ellipse: the host took a vCPU 154x (up to 110 ms)" in note[0]
    results = tmp_path / "results.json"
    results.write_text(json.dumps([{"task": "line", "timing": {"valid": True, "invalid_reasons": []}},
                                   {"task": "ellipse", "timing": late}]))
    assert not_real_time(results) == ["ellipse: the host took a vCPU 154x (up to 110 ms)"]
    assert not_real_time(tmp_path / "missing.json") == []


def test_the_random_tasks_verdict_counts_what_it_did_not_judge(tmp_path):
    tasks = tmp_path / "random-tasks.json"
    tasks.write_text(json.dumps({"tasks": [
        {"name": "rline1", "task": "line", "from": [0.1, 0.4, 0.0], "to": [0.0, 0.5, 0.2]},
        {"name": "rline2", "task": "line", "from": [0.2, 0.4, 0.1], "to": [0.0, 0.6, 0.2]}]}))
    late = {"valid": False, "invalid_reasons": ["the host took a vCPU 47x (up to 100 ms)"]}
    entries = {"random-ksom-min-norm": entry("random-ksom-min-norm", {
        "rline1": {"rms_error_mm": 1.13, "timing": late}, "rline2": {"rms_error_mm": 0.35}})}
    rows = random_tasks_table(entries, tasks)
    assert next(r for r in rows if r.startswith("| rline1 ")).endswith("| 1.130 ‡ |")
    assert next(r for r in rows if r.startswith("| all ")).endswith("| met (1 not judged ‡) |")


def test_a_failed_retry_keeps_the_attempt_that_completed(tmp_path):
    from rigtools.scoring.reproduce import Attempt, kept_attempt
    late = Attempt(0, ["line: the host took a vCPU 23x (up to 60 ms)"], "", tmp_path / "a", 87.0)
    fault = Attempt(1, [], "rig: sim_arm exited with 1", tmp_path / "b", 12.0)
    kept, note = kept_attempt([late, fault])
    assert kept is late
    assert note == "attempt 2 failed (exit 1): sim_arm exited with 1; attempt 1 kept"
    good = Attempt(0, [], "", tmp_path / "c", 86.0)
    kept, note = kept_attempt([late, good])
    assert kept is good and note == "windows not real-time: line: the host took a vCPU 23x (up to 60 ms)"
    kept, note = kept_attempt([fault, fault])
    assert kept is None and note.startswith("attempt 1 failed (exit 1)")
    assert kept_attempt([good]) == (good, "")


def test_a_goal_met_by_a_real_time_window_is_judged_beside_one_that_was_not():
    from rigtools.scoring.reproduce_report import goals_table
    late = {"valid": False, "invalid_reasons": ["the kernel held a vCPU's real-time threads 2x (up to 32 ms)"]}
    entries = {
        "ksom-min-norm": {**entry("ksom-min-norm", {"ellipse": {"rms_error_mm": 0.267}}), "rig": "powercube7"},
        "ksom-paper-min-norm": {**entry("ksom-paper-min-norm", {"ellipse": {"rms_error_mm": 7.2, "timing": late}}),
                                "rig": "powercube7"},
    }
    ellipse = next(r for r in goals_table(entries, {}, {"positioning": "", "tracking": "why"})
                   if r.startswith("| ellipse r.m.s. ≤ 0.68 mm"))
    assert "0.267 (ksom-min-norm)" in ellipse and "met, aim met" in ellipse, ellipse
