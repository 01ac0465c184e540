"""make reproduce's training-seed table (issue 14: every seed within 2× of the median)."""
import json
import subprocess

import pytest

from rigtools.scoring import seed_spread
from rigtools.scoring.reproduce import KSOM_EXPERIMENT


def study(tmp_path, scores):
    path = tmp_path / seed_spread.STUDY_FILE
    path.write_text(json.dumps({"seeds": 3, "scores": scores}))
    return path


def score(task, values, w3=1, law="configured (controller.yaml ksom.servo) + ff", unit="mm"):
    return {"law": law, "w3": w3, "task": task, "group": task, "unit": unit, "values": values}


def test_the_verdict_names_the_worst_spread_and_judges_it_against_twice_the_median(tmp_path):
    path = study(tmp_path, [score("line", [0.14, 0.15, 0.16]),
                            score("ellipse", [0.17, 0.18, 0.40], w3=100),      # 0.40 / 0.18 = 2.22
                            score("line", [9.0, 9.0, 90.0], law="paper (P, winner's ΣhA)")])   # not the configured law
    rows = seed_spread.configured_scores(path)
    assert [(r["map"], r["task"]) for r in rows] == [("min-norm", "line"), ("weighted", "ellipse")]
    verdict = seed_spread.verdict_row(rows)
    assert "worst / median 2.22 (weighted ellipse)" in verdict and "**missed**" in verdict, verdict
    table = seed_spread.table(rows)
    assert table[2] == "| min-norm | line | mm | 0.14 | 0.15 | 0.16 | 0.15 | 0.16 | 1.07 |"
    assert table[3].endswith("| 0.18 | 0.40 | 2.22 * |")
    fine = seed_spread.configured_scores(study(tmp_path, [score("line", [0.14, 0.15, 0.29])]))
    assert "| met |" in seed_spread.verdict_row(fine)


def test_a_lost_seed_fails_the_rule(tmp_path):
    rows = seed_spread.configured_scores(study(tmp_path, [score("rpos3", [0.02, None, 0.02], unit="px")]))
    assert "**missed**" in seed_spread.verdict_row(rows)
    assert "| 0.020 | lost | 0.020 |" in seed_spread.table(rows)[2]


def test_a_study_without_the_configured_law_is_refused(tmp_path):
    with pytest.raises(ValueError, match="no scores of the configured law"):
        seed_spread.configured_scores(study(tmp_path, [score("line", [1, 2, 3], law="paper + ff")]))


def test_no_study_no_section(tmp_path):
    assert seed_spread.section(tmp_path / "absent.json") == []


def test_the_study_writes_every_task_of_both_maps(tmp_path):
    # the real ksom_experiment, one seed on a short training: the JSON the report reads
    path = tmp_path / "study.json"
    subprocess.run([str(KSOM_EXPERIMENT), "--seeds", "1", "--patterns", "20000", "--laws", "configured", "--quiet",
                    "--json", str(path)], check=True, stdout=subprocess.DEVNULL)
    rows = seed_spread.configured_scores(path)
    assert {r["map"] for r in rows} == {"min-norm", "weighted"}
    assert {r["task"] for r in rows} == {"line", "ellipse", "positioning", "rline1", "rline2", "rline3",
                                         "rpos1", "rpos2", "rpos3"}
    assert all(len(r["values"]) == 1 for r in rows)
    assert {r["unit"] for r in rows if r["task"].startswith(("positioning", "rpos"))} == {"px"}
    assert seed_spread.section(path)[0] == "## Training seeds (kinematic study)"
