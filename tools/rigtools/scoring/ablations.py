"""Issue 14's remedies, each an ablation, in `make reproduce`: every law of the
kinematic study (the same `ksom_experiment --seeds N --json FILE` run as the
seed table), median / worst over the seeds, beside the exact-Jacobian reference."""
from __future__ import annotations

import json
from pathlib import Path

from .seed_spread import MAPS, spread

PAPER_TASKS = (("line", "line (mm)"), ("ellipse", "ellipse (mm)"), ("positioning", "positioning (px)"))
RANDOM_TASKS = (("rline", "random lines, worst (mm)"), ("rpos", "random positionings, worst (px)"))


def by_law(path: Path) -> list[tuple[str, str, dict[str, list]]]:
    """(law, map, {task: per-seed values}) in the study's order of laws, min-norm before weighted."""
    rows: dict[tuple[str, float], dict[str, list]] = {}
    for s in json.loads(path.read_text())["scores"]:
        rows.setdefault((s["law"], float(s["w3"])), {})[s["task"]] = s["values"]
    laws = list(dict.fromkeys(law for law, _ in rows))
    return [(law, MAPS.get(w3, f"W3={w3:g}"), rows[(law, w3)])
            for law in laws for w3 in sorted(w for l, w in rows if l == law)]


def fmt(value: float, unit: str) -> str:
    """A value as the seed table shows it; a lost seed is infinitely bad."""
    return "lost" if value == float("inf") else ("{:.3f}" if unit == "px" else "{:.2f}").format(value)


def cell(values: list | None, unit: str) -> str:
    if not values:
        return "—"
    med, worst, _ = spread(values)
    return f"{fmt(med, unit)} / {fmt(worst, unit)}"


def worst_of(tasks: dict[str, list], prefix: str, unit: str) -> str:
    values = [v for name, vs in tasks.items() if name.startswith(prefix) for v in vs]
    return fmt(spread(values)[1], unit) if values else "—"


def table(rows: list[tuple[str, str, dict[str, list]]]) -> list[str]:
    out = ["| law | map | " + " | ".join(name for _, name in PAPER_TASKS + RANDOM_TASKS) + " |",
           "|---|---|" + "---|" * (len(PAPER_TASKS) + len(RANDOM_TASKS))]
    for law, map_name, tasks in rows:
        cells = [cell(tasks.get(task), "px" if task == "positioning" else "mm") for task, _ in PAPER_TASKS]
        cells += [worst_of(tasks, prefix, "px" if prefix == "rpos" else "mm") for prefix, _ in RANDOM_TASKS]
        out.append(f"| {law} | {map_name} | " + " | ".join(cells) + " |")
    return out


def section(path: Path) -> list[str]:
    """REPORT.md's ablation section; empty when the study did not run."""
    if not path.exists():
        return []
    rows = by_law(path)
    seeds = max(len(v) for _, _, tasks in rows for v in tasks.values())
    return ["## Issue 14's remedies, one at a time (kinematic study)", "",
            f"The kinematic study's every law on the maps of the seed table (seeds 1–{seeds}, both weightings, "
            "each polished as `make run`'s; the paper-literal column of the rig's table uses the paper's "
            "unpolished map instead), in the same loop: features at 30 Hz, 40 ms late, 0.03 px noise, no LCM, "
            "each task from the home pose. Cells: median / worst over the seeds; line and ellipse r.m.s. "
            "|tip − target| over the whole task (mm), positioning r.m.s. true pixel error over its last 1 s "
            "(px); the random columns: the worst seed of the three random tasks. Laws: `paper` = Eq. 29's "
            "winner's ΣhA in a P law; `+ ff` = the target's image velocity fed forward; `continuous` = Ā "
            "blended over the k nearest nodes by their distance in feature space; `pull` = the null-space "
            "term towards θ_map(u) with the map's own projector (`plain blend`: without the leak "
            "corrections); `winner + pull` = the pull on the piecewise-constant map; `integral` = integral "
            "action on the image error; `learn` = the on-line Eq. 27 refinement (`--learn`); `delay` = the "
            "40 ms feature delay compensated; `configured` = what `make run` uses (the table above); "
            "`ibvs-global-ff` = the exact model Jacobian, the reference. The rig's own figures for the "
            "configured and paper-literal laws are the tables above.", ""] + table(rows) + [""]
