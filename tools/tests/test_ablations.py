"""make reproduce's ablation table (issue 14: the remedies, each an ablation in the report)."""
import json
import subprocess

from rigtools.scoring import ablations
from rigtools.scoring.reproduce import KSOM_EXPERIMENT


def score(law, task, values, w3=1, unit="mm"):
    return {"law": law, "w3": w3, "task": task, "group": task, "unit": unit, "values": values}


def test_each_law_and_map_gets_its_median_and_worst_in_the_studys_order(tmp_path):
    path = tmp_path / "study.json"
    path.write_text(json.dumps({"seeds": 3, "scores": [
        score("paper + ff", "line", [3.0, 1.0, 2.0], w3=100),
        score("paper + ff", "line", [9.0, 5.0, 7.0]),
        score("paper + ff", "positioning", [0.02, None, 0.01], unit="px"),
        score("paper + ff", "rline1", [1.0, 1.5, 1.2]),
        score("paper + ff", "rline2", [2.5, 1.0, 1.1]),
        score("configured + ff", "ellipse", [0.2, 0.3, 0.1]),
    ]}))
    rows = ablations.table(ablations.by_law(path))
    assert rows[0].startswith("| law | map | line (mm) | ellipse (mm) | positioning (px) | random lines")
    body = rows[2:]
    assert [r.split(" | ")[:2] for r in body] == [["| paper + ff", "min-norm"], ["| paper + ff", "weighted"],
                                                  ["| configured + ff", "min-norm"]]
    # min-norm before weighted; a lost seed is the worst; the random column: the worst seed of any random line
    assert body[0] == "| paper + ff | min-norm | 7.00 / 9.00 | — | 0.020 / lost | 2.50 | — |"
    assert body[1] == "| paper + ff | weighted | 2.00 / 3.00 | — | — | — | — |"
    assert body[2] == "| configured + ff | min-norm | — | 0.20 / 0.30 | — | — | — |"


def test_no_study_no_section(tmp_path):
    assert ablations.section(tmp_path / "absent.json") == []


def test_the_real_study_has_every_remedy_and_the_reference(tmp_path):
    # the real ksom_experiment, one seed on a short training, every law: the JSON the report reads
    path = tmp_path / "study.json"
    subprocess.run([str(KSOM_EXPERIMENT), "--seeds", "1", "--patterns", "20000", "--quiet", "--json", str(path)],
                   check=True, stdout=subprocess.DEVNULL)
    section = ablations.section(path)
    laws = [r.split(" | ")[0][2:] for r in section if r.startswith("| ") and not r.startswith("| law")
            and not r.startswith("|---")]
    for needle in ("paper (P", "continuous + ff", "pull", "learn", "delay", "configured", "ibvs-global-ff"):
        assert any(needle in law for law in laws), (needle, laws)
    assert all(laws.count(law) == 2 for law in laws)      # both maps, each law
