"""reproduction/REPORT.md and REPORT.html (the same page, self-contained with
its figures embedded): the paper-vs-rig tables and every figure, from the
runs `rig reproduce` just made (nothing is carried over from earlier runs)."""
from __future__ import annotations

import os
import platform
import subprocess
from datetime import datetime
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from rigcommon.config import REPO_ROOT, process_config  # noqa: E402

from .html_report import write_html  # noqa: E402
from .report import ksom_figures, save  # noqa: E402
from .results import legend  # noqa: E402
from .run_log import load_run  # noqa: E402
from .scores import joint_travel_rad  # noqa: E402
from .seed_spread import STUDY_FILE, configured_scores, section, verdict_row  # noqa: E402
from . import ablations  # noqa: E402

POWERCUBE7_COLUMNS = ["ksom-min-norm", "ksom-weighted", "ksom-paper-min-norm", "ksom-paper-weighted",
                      "ibvs-global", "ibvs-global-ff", "ibvs-local"]

# Why a goal is missed, by figure: stated once here, shown only beside a miss,
# and backed by the side-by-side columns of the same table.
def limits(speed_m_s: float, kp: float, ksom_kp: float) -> dict[str, str]:
    return {
        "positioning": "the tracker's noise (≈0.03 px per coordinate) and the KSOM's local ΣhA at the goal set the "
                       "floor the proportional loop settles to",
        "tracking": f"with feed-forward the residual is the error of the learnt inverse on the 7×7×7 lattice "
                    f"divided by Kp (= {ksom_kp:g} s⁻¹; compare the ibvs-global-ff column: the same loop with the "
                    "exact model Jacobian) and the 30 Hz, ≈40 ms-delayed feature loop; without feed-forward (the "
                    f"paper-literal columns) the loop also lags by v/Kp ({100 * speed_m_s:g} cm/s at Kp = {kp:g} s⁻¹ "
                    f"≈ {1e3 * speed_m_s / kp:.0f} mm)",
    }


def law_of(entries: dict, label: str) -> str:
    """The law and options of an experiment as its controller stated them (results' law_detail)."""
    said = [r.get("law_detail") for r in entries.get(label, {}).get("results", []) if r.get("law_detail")]
    return said[0] if said else "as config/controller.yaml ksom.servo says"


def by_task(entry: dict) -> dict[str, dict]:
    return {r["task"]: r for r in entry["results"]}


INVALID_MARK = "‡"


def timing_valid(result: dict) -> bool:
    """False when the run's timing check (scoring.timing) found the window not real-time."""
    return (result.get("timing") or {}).get("valid", True)


def cell(entry: dict | None, task: str, key: str, spec: str = "{:.3f}") -> str:
    r = by_task(entry).get(task) if entry else None
    value = r.get(key) if r else None
    return "—" if value is None else spec.format(value) + ("" if timing_valid(r) else f" {INVALID_MARK}")


def invalid_windows(entries: dict) -> list[str]:
    """The footnote of every table: which scored windows were not real-time, and why."""
    found = [f"{e['label']} / {r['task']}: " + "; ".join(r["timing"]["invalid_reasons"])
             for e in entries.values() for r in e["results"] if not timing_valid(r)]
    return [f"{INVALID_MARK} not a real-time measurement (kept after a retry; the goals do not judge it): "
            + " · ".join(found) + "."] if found else []


def joint3_travel(entry: dict) -> dict[str, float]:
    """Joint-3 travel per task (rad, scores.joint_travel_rad), from SIM_TRUTH
    of the scored phase in the run's log."""
    out = {}
    if not Path(entry["log"]).exists():
        return out
    for task, s in load_run(entry["log"]).items():
        _, q = s.array("q")
        if q.ndim == 2 and q.shape[0] > 1:
            out[task] = joint_travel_rad(q[:, 2])
    return out


def verdict(ok: bool | None) -> str:
    return "—" if ok is None else "met" if ok else "**missed**"


def best(entries: dict, labels, task: str, key: str):
    """Smallest value of `key` for `task` over the labelled runs whose window was real-time, with its label."""
    results = [(by_task(entries[lb]).get(task, {}), lb) for lb in labels if lb in entries]
    values = [(r[key], lb) for r, lb in results if r.get(key) is not None and timing_valid(r)]
    return min(values) if values else (None, None)


# Issue 14's table: per figure what it must reach and what it aims at.
KSOM_GOALS = {"min-norm": {"positioning": (0.05, 0.02), "line": (0.7, 0.35), "ellipse": (0.68, 0.3)},
              "weighted": {"positioning": (0.05, 0.02), "line": (1.3, 0.6), "ellipse": (0.62, 0.3)}}
JOINT3_REDUCTION = 10.0     # the weighted map's joint-3 travel at least this many times smaller


def goals_table(entries: dict, travel: dict, why: dict[str, str]) -> list[str]:
    rows = ["| goal | measured | result | what limits it |", "|---|---|---|---|"]

    def row(text, value, label, must, aim, limit, judged_none=""):
        ok = None if value is None else value <= must
        shown = (judged_none or "—") if value is None else f"{value:.3f} ({label})"
        result = verdict(ok) if not ok else f"met, aim {'met' if value <= aim else 'missed'}"
        rows.append(f"| {text} | {shown} | {result} | {limit if ok is False else ''} |")

    for w, goals in KSOM_GOALS.items():
        labels = [f"ksom-{w}", f"ksom-paper-{w}"]
        for task, key, unit, limit in (("positioning", "final_error_px", "px", why["positioning"]),
                                       ("line", "rms_error_mm", "mm", why["tracking"]),
                                       ("ellipse", "rms_error_mm", "mm", why["tracking"])):
            must, aim = goals[task]
            figure = "final error" if task == "positioning" else "r.m.s."
            unjudged = any(key in r and not timing_valid(r) for lb in labels if lb in entries
                           for r in [by_task(entries[lb]).get(task, {})])
            # a window that was not real-time is not judged; the goal is, on the other column, only
            # when that column meets it (the unjudged one could only have met it too)
            found = best(entries, labels, task, key)
            if unjudged and (found[0] is None or found[0] > must):
                found = (None, None)
            row(f"{task} {figure} ≤ {must} {unit} (aim ≤ {aim}), ksom {w}", *found,
                must, aim, limit, f"not judged: a window not real-time {INVALID_MARK}" if unjudged else "")
    for task in ("line", "ellipse"):
        a, b = travel.get("ksom-min-norm", {}).get(task), travel.get("ksom-weighted", {}).get(task)
        ok = None if a is None or b is None else b * JOINT3_REDUCTION <= a
        shown = "—" if ok is None else f"{a:.3f} → {b:.3f} rad ({a / b:.0f}× smaller)" if b else f"{a:.3f} → 0 rad"
        rows.append(f"| joint-3 travel ≥ {JOINT3_REDUCTION:.0f}× smaller with the weighted map, {task} | {shown} | "
                    f"{verdict(ok)} | |")
    crossed = [f"{e['label']}/{r['task']}" for e in entries.values() for r in e["results"]
               if (r.get("min_joint_limit_margin_rad") or 0) <= 0 or (r.get("max_joint_speed_ratio") or 0) > 1]
    runs = sum(len(e["results"]) for e in entries.values())
    rows.append(f"| no joint or velocity limit crossed in any run | {runs} task runs, crossed: "
                f"{', '.join(crossed) or 'none'} | {verdict(not crossed if runs else None)} | |")
    return rows


def seed1_table(entries: dict, cfg, travel: dict) -> list[str]:
    cols = [c for c in POWERCUBE7_COLUMNS if c in entries]
    paper = {t: cfg.tasks[t].get("paper", {}) for t in ("positioning", "line", "ellipse")}
    head = ["| task | figure | paper (min-norm / weighted) | " + " | ".join(cols) + " |",
            "|---|---|---|" + "---|" * len(cols)]
    rows = []

    def add(task, name, key, paper_text, spec="{:.3f}"):
        rows.append(f"| {task} | {name} | {paper_text} | " + " | ".join(cell(entries[c], task, key, spec) for c in cols)
                    + " |")

    add("positioning", "final error (px)", "final_error_px", f"{paper['positioning'].get('final_error_px', '—')}")
    add("positioning", "settle time (s)", "settle_time_s", "—", "{:.1f}")
    for t in ("line", "ellipse"):
        p = paper[t]
        add(t, "r.m.s. error (mm)", "rms_error_mm", f"{p.get('rms_mm_min_norm')} / {p.get('rms_mm_weighted')}")
        add(t, "r.m.s. error (px)", "rms_error_px", f"{p.get('rms_px_min_norm')} / {p.get('rms_px_weighted')}")
        add(t, "max error (px)", "max_error_px", "±3 px, Fig. 13" if t == "line" else "±1 px, Fig. 19")
        rows.append(f"| {t} | joint-3 travel (rad) | smaller with weighted (Figs 15, 21) | "
                    + " | ".join("—" if t not in travel.get(c, {}) else f"{travel[c][t]:.3f}" for c in cols) + " |")
    for t in ("positioning", "line", "ellipse"):
        add(t, "min joint-limit margin (rad)", "min_joint_limit_margin_rad", "within limits")
        add(t, "max joint speed / limit", "max_joint_speed_ratio", "within limits", "{:.2f}")
    return head + rows


RANDOM_COLUMNS = ["random-ksom-min-norm", "random-ksom-weighted", "random-ibvs-global-ff"]
RANDOM_TASKS = "random-tasks.json"     # the task file rig reproduce writes into the report folder


def random_tasks_table(entries: dict, task_file: Path) -> list[str]:
    """Issue 14's generalisation check: the paper's goals on the random tasks (task file)."""
    cols = [c for c in RANDOM_COLUMNS if c in entries]
    if not cols:
        return []
    from rigcommon.config import load_yaml
    tasks = load_yaml(task_file)["tasks"] if task_file.exists() else []
    rows = ["| task | from / start → to / goal (m) | figure | " + " | ".join(cols) + " |",
            "|---|---|---|" + "---|" * len(cols)]
    ok = {c: [] for c in cols}
    unjudged = {c: 0 for c in cols}
    for t in tasks:
        line = t["task"] == "line"
        a, b = (t["from"], t["to"]) if line else (t["start"], t["goal"])
        key, name = ("rms_error_mm", "r.m.s. error (mm)") if line else ("final_error_px", "final error (px)")
        shown = []
        for c in cols:
            r = by_task(entries[c]).get(t["name"], {})
            value = r.get(key)
            w = "weighted" if "weighted" in c else "min-norm"
            if c.startswith("random-ksom") and timing_valid(r):
                ok[c].append(value is not None and value <= KSOM_GOALS[w]["line" if line else "positioning"][0])
            elif c.startswith("random-ksom"):
                unjudged[c] += 1
            shown.append(cell(entries[c], t["name"], key))
        where = " → ".join("(" + ", ".join(f"{x:.3f}" for x in p) + ")" for p in (a, b))
        rows.append(f"| {t['name']} | {where} | {name} | " + " | ".join(shown) + " |")
    bounds = "; ".join(f"{w}: line ≤ {g['line'][0]} mm, positioning ≤ {g['positioning'][0]} px"
                       for w, g in KSOM_GOALS.items())
    rows.append(f"| all | | within the paper's tasks' must-reach bounds ({bounds}) | "
                + " | ".join(verdict(all(ok[c]) if ok[c] else None)
                             + (f" ({unjudged[c]} not judged {INVALID_MARK})" if unjudged[c] else "")
                             if c.startswith("random-ksom") else "(reference)" for c in cols) + " |")
    def left(a: dict) -> str:
        after = f" after {a['seconds']:.0f} s"
        if a.get("error_px") is not None:
            return f"|e| {a['error_px']:.2f} px" + after
        return "no features" + after + ("; " + ", ".join(a["unseen"]) if a.get("unseen") else "")

    missed = [f"{t['name']} in {c} ({left(a)})" for t in tasks for c in cols
              if (a := by_task(entries[c]).get(t["name"], {}).get("approach")) and not a["reached"]]
    if missed:
        rows += ["", "Approach timed out (scored from wherever the arm was, not from the task's start): "
                 + "; ".join(missed) + "."]
    return rows


def seed2_table(entries: dict) -> list[str]:
    rbf, pd = entries.get("vertical2-pd-rbf"), entries.get("vertical2-pd")
    rows = ["| square wave | figure | pd-rbf | pd | paper (Figs 2, 3) |", "|---|---|---|---|---|"]
    for task in ("square-x", "square-y"):
        for name, key, spec in (("steady-state error (px)", "steady_state_error_px", "{:.2f}"),
                                ("rise time (s)", "rise_time_s", "{:.2f}"),
                                ("overshoot (px)", "overshoot_px", "{:.2f}"),
                                ("r.m.s. error (px)", "rms_error_px", "{:.2f}"),
                                ("max joint speed / limit", "max_joint_speed_ratio", "{:.2f}")):
            paper = "PD leaves an offset that the RBF term removes" if key == "steady_state_error_px" else "—"
            rows.append(f"| {task} | {name} | {cell(rbf, task, key, spec)} | {cell(pd, task, key, spec)} | {paper} |")
        a = by_task(rbf).get(task, {}).get("steady_state_error_px") if rbf else None
        b = by_task(pd).get(task, {}).get("steady_state_error_px") if pd else None
        ok = None if a is None or b is None else a < b
        rows.append(f"| {task} | RBF compensation lowers the steady-state error | {verdict(ok)} | | |")
    return rows


def joint3_figure(entries: dict, out: Path) -> list[tuple[str, Path]]:
    """Seed 1 Figs 15 and 21: θ3 with the minimum-norm and the weighted map."""
    figs = []
    runs = {w: load_run(entries[f"ksom-{w}"]["log"]) for w in ("min-norm", "weighted")
            if f"ksom-{w}" in entries and Path(entries[f"ksom-{w}"]["log"]).exists()}
    for task, fig_no in (("line", 15), ("ellipse", 21)):
        fig, ax = plt.subplots(figsize=(7, 3))
        for w, series in runs.items():
            if task in series:
                t, q = series[task].array("q")
                if q.ndim == 2:
                    ax.plot(t, q[:, 2], label=w)
        ax.set(xlabel="t (s)", ylabel="θ3 (rad)", title=f"Fig. {fig_no}: joint 3 while tracking the {task}")
        if ax.lines:
            ax.legend()
        else:
            ax.text(0.5, 0.5, f"no ksom run of the {task} in this report", ha="center", va="center",
                    transform=ax.transAxes)
        figs.append((f"Fig. {fig_no}: joint 3, minimum norm vs weighted ({task})", save(fig, out, f"fig{fig_no}-joint3.png")))
    return figs


def configuration_figure(entries: dict, cfg, out: Path) -> list[tuple[str, Path]]:
    """Seed 1 Figs 16 and 22: the arm's configuration along the path (stick figures)."""
    figs = []
    for task, fig_no in (("line", 16), ("ellipse", 22)):
        fig = plt.figure(figsize=(10, 4.5))
        for k, w in enumerate(("min-norm", "weighted")):
            e = entries.get(f"ksom-{w}")
            ax = fig.add_subplot(1, 2, k + 1, projection="3d")
            if e and Path(e["log"]).exists():
                series = load_run(e["log"]).get(task)
                if series is not None:
                    _, q = series.array("q")
                    for qi in q[:: max(1, len(q) // 8)] if q.ndim == 2 else []:
                        p = np.array([f[:3, 3] for f in cfg.robot.frames(qi)])
                        ax.plot(p[:, 0], p[:, 1], p[:, 2], "-o", markersize=2, linewidth=1)
            ax.set(title=f"{w}", xlabel="x", ylabel="y", zlabel="z")
        fig.suptitle(f"Fig. {fig_no}: robot configuration while tracking the {task}")
        figs.append((f"Fig. {fig_no}: configurations along the {task}", save(fig, out, f"fig{fig_no}-configurations.png")))
    return figs


def write_report(out: Path, entry_list: list[dict], trained: dict, cfg7, kp: float, started: datetime,
                 seconds: float) -> Path:
    entries = {e["label"]: e for e in entry_list}
    travel = {e["label"]: joint3_travel(e) for e in entry_list if e["rig"] == "powercube7"}
    cfg_ctrl = process_config("controller", "powercube7")
    cpu = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                if line.startswith("model name")), platform.machine())
    rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                         cwd=REPO_ROOT).stdout.strip()
    md = ["# Reproduction of both papers", "",
          "Written by `make reproduce` (`rig reproduce`); every number and figure below comes from the runs it "
          "just made. Do not edit by hand — rerun it.", "",
          f"* date: {started:%Y-%m-%d %H:%M} UTC; took {seconds / 60:.1f} min",
          f"* machine: {cpu}, {os.cpu_count()} cores; git {rev}",
          f"* line at {cfg7.tasks['line']['speed_m_s'] * 100:g} cm/s, ellipse period {cfg7.tasks['ellipse']['period_s']:g} s "
          f"(the paper gives no speed); Kp = {kp:g} s⁻¹ for the ibvs laws and the paper-literal ksom law, "
          f"{cfg_ctrl['ksom']['servo']['kp']:g} s⁻¹ for the configured ksom law (the paper's 0.05 read literally is a "
          "20 s time constant)", ""]
    md += ["## Training", ""] + [f"* {w}: `{Path(t['model']).name}`, {t['seconds']:.1f} s (training and caching)"
                                 for w, t in trained.items()] + [""]
    why = limits(cfg7.tasks["line"]["speed_m_s"], kp, cfg_ctrl["ksom"]["servo"]["kp"])
    study = out / STUDY_FILE
    seed_rows = [verdict_row(configured_scores(study))] if study.exists() else []
    md += ["## Goals", ""] + goals_table(entries, travel, why) + seed_rows + [""]
    md += ["## Seed 1 (KSOM, PowerCube 7-DOF): paper vs rig", "",
           f"Columns: the law and the map's weighting. `ksom-*`: the configured ksom law, what `make run` uses "
           f"({law_of(entries, 'ksom-min-norm')}); `ksom-paper-*`: the paper-literal law (`--ksom-paper`: the winner's "
           f"precomputed ΣhA, P law at Kp = {cfg_ctrl['kp']:g} s⁻¹, no feed-forward) with the paper's map (its "
           "training alone, `ksom_train --no-polish`); `-ff` = with "
           "the target's image velocity fed forward.", ""]
    md += seed1_table(entries, cfg7, travel) + [""]
    powercube7 = {k: e for k, e in entries.items() if e["rig"] == "powercube7"}
    md += invalid_windows({k: e for k, e in powercube7.items() if not k.startswith("random-")}) + [""]
    random_rows = random_tasks_table(entries, out / RANDOM_TASKS)
    if random_rows:
        md += ["### The same laws on random tasks inside Table 2", "",
               "Three lines and three positionings drawn inside Table 2 (shrunk by 10 % per side) by a fixed "
               "seed: the kinematic study's own (`ksom_experiment --print-tasks`, written to "
               "`random-tasks.json`), run with `rig run --tasks`; the configured ksom law with both maps, and "
               "ibvs-global-ff (the exact model Jacobian) as the reference.", ""] + random_rows + [""]
        md += invalid_windows({k: e for k, e in powercube7.items() if k.startswith("random-")}) + [""]
    md += section(study)
    md += ablations.section(study)
    md += ["## Seed 2 (PD + RBF gravity compensation, 2-DOF vertical arm)", ""] + seed2_table(entries) + [""]
    md += invalid_windows({k: e for k, e in entries.items() if e["rig"] == "vertical2"}) + [""]
    md += ["What the figures mean (both tables):", ""] + [f"* {line}" for line in
                                                          legend([r for e in entry_list for r in e["results"]])]
    md += ["* joint-3 travel: Σ |Δθ3| over the scored phase (SIM_TRUTH)", ""]
    md += ["## Runs", "", "| experiment | command | exit | attempts | time (s) |", "|---|---|---|---|---|"]
    md += [f"| {e['label']} | `rig {e['command'].replace(str(REPO_ROOT) + '/', '')}` | {e['exit']} | "
           f"{e['attempts']}{' (' + e['first_failure'] + ')' if e.get('first_failure') else ''} | {e['seconds']:.0f} |"
           for e in entry_list] + [""]
    figures = []
    for w in trained:
        figures += [(f"{title}, {w} map", path) for title, path in ksom_figures(out / f"ksom-analysis-{w}")]
    figures += joint3_figure(entries, out) + configuration_figure(entries, cfg7, out)
    md += ["## Figures", ""] + [f"### {title}\n\n![{title}]({path.relative_to(out)})\n" for title, path in figures]
    for e in entry_list:
        pngs = sorted((out / e["label"]).glob("*.png"))
        if pngs:
            md += [f"### {e['label']}", ""] + [f"![{p.stem}]({p.relative_to(out)})" for p in pngs] + [""]
    path = out / "REPORT.md"
    path.write_text("\n".join(md))
    write_html(path, out / "REPORT.html", "Reproduction of both papers")
    return path
