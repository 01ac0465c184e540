"""Issue 14's rule that a result must not depend on the training seed, in `make reproduce`: the
kinematic study (`ksom_experiment --seeds N --laws configured --json FILE`: N maps of each
weighting trained with seeds 1..N, the configured ksom law on the paper's and the random tasks,
no LCM) and its verdict, every seed within SPREAD_LIMIT× of the median on every task."""
from __future__ import annotations

import json
import statistics
import subprocess
from pathlib import Path

from rigcommon.parent_death import die_with_parent

SPREAD_LIMIT = 2.0
SEEDS = 5
CONFIGURED = "configured"        # the study's name of the configured law starts with this
STUDY_FILE = "seed-spread.json"
MAPS = {1.0: "min-norm", 100.0: "weighted"}


def run_study(ksom_experiment: Path, out: Path, seeds: int = SEEDS) -> Path:
    """Runs the study, every law (50 s on one core for 5 seeds, most of it training the 10 maps; the
    ablation table reads the other laws); returns its JSON file."""
    path = out / STUDY_FILE
    subprocess.run([str(ksom_experiment), "--seeds", str(seeds), "--quiet", "--json", str(path)],
                   check=True, stdout=subprocess.DEVNULL, preexec_fn=die_with_parent)
    return path


def configured_scores(path: Path) -> list[dict]:
    """The configured law's rows of the study: map, task, unit, per-seed values."""
    study = json.loads(path.read_text())
    rows = [s for s in study["scores"] if s["law"].startswith(CONFIGURED)]
    if not rows:
        raise ValueError(f"{path}: no scores of the configured law")
    return [{"map": MAPS.get(float(s["w3"]), f"W3={s['w3']:g}"), "task": s["task"], "unit": s["unit"],
             "values": s["values"]} for s in rows]


def spread(values: list[float | None]) -> tuple[float, float, float]:
    """median, worst, worst / median (a lost seed, null in the JSON, is infinitely worse)."""
    finite = [v for v in values if v is not None]
    worst = float("inf") if len(finite) < len(values) else max(finite)
    med = statistics.median(float("inf") if v is None else v for v in values)
    return med, worst, worst / med if med > 0 else float("inf")


def table(rows: list[dict]) -> list[str]:
    seeds = max(len(r["values"]) for r in rows)
    out = ["| map | task | unit | " + " | ".join(f"seed {i}" for i in range(1, seeds + 1)) +
           " | median | worst | worst / median |",
           "|---|---|---|" + "---|" * seeds + "---|---|---|"]
    for r in rows:
        med, worst, ratio = spread(r["values"])
        spec = "{:.3f}" if r["unit"] == "px" else "{:.2f}"
        cells = ["lost" if v is None else spec.format(v) for v in r["values"]]
        mark = "" if ratio <= SPREAD_LIMIT else " *"
        out.append(f"| {r['map']} | {r['task']} | {r['unit']} | " + " | ".join(cells) +
                   f" | {spec.format(med)} | {spec.format(worst)} | {ratio:.2f}{mark} |")
    return out


def verdict_row(rows: list[dict]) -> str:
    """The Goals table's row: the largest worst / median, where it is, met or missed."""
    ratio, where = max((spread(r["values"])[2], f"{r['map']} {r['task']}") for r in rows)
    seeds = max(len(r["values"]) for r in rows)
    ok = ratio <= SPREAD_LIMIT
    tasks = len({r["task"] for r in rows})
    return (f"| every training seed within {SPREAD_LIMIT:g}× of the median, ksom both maps (kinematic study, "
            f"{seeds} seeds per map, {tasks} tasks) | worst / median {ratio:.2f} ({where}) | "
            f"{'met' if ok else '**missed**'} | {'' if ok else 'the maps of some seeds (see the seed table)'} |")


def section(path: Path) -> list[str]:
    """REPORT.md's section on the training seeds; empty when the study did not run."""
    if not path.exists():
        return []
    rows = configured_scores(path)
    return ["## Training seeds (kinematic study)", "",
            f"`ksom_experiment --seeds {max(len(r['values']) for r in rows)}`: maps of both "
            "weightings trained with seeds 1–5 (the rig uses the config's seed), each polished as "
            "`make run`'s, the configured ksom law in the kinematic loop (features at 30 Hz, 40 ms late, "
            "0.03 px noise; no LCM), on the paper's tasks and the random ones above, each from the home "
            "pose (the rig's scenario starts each task where the one before ended). Line and ellipse: r.m.s. |tip − target| over the whole task (mm); "
            f"positioning: r.m.s. of the true pixel error over its last 1 s (px). * = a seed beyond "
            f"{SPREAD_LIMIT:g}× the median.", ""] + table(rows) + [""]
