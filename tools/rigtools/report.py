"""rig report RUN_DIR|LOG: the papers' figures (PNG) from a run's log and a
markdown page with the results table and the figures."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from rigcommon.config import load_rig  # noqa: E402

from .run_log import load_run  # noqa: E402
from .results import COLUMNS, fmt, limit_violations  # noqa: E402


def add_arguments(parser) -> None:
    parser.add_argument("run", help="run folder (runs/<time>) or an .lcmlog")
    parser.add_argument("--rig", help="rig of the log (default: from results.json, else powercube7)")


def run(args) -> int:
    path = Path(args.run)
    if not path.exists():
        print(f"rig report: {path}: no such run folder or log", file=sys.stderr)
        return 2
    out = write_report(path, args.rig)
    print(out)
    return 0


def find_log(path: Path) -> Path:
    if path.is_file():
        return path
    logs = sorted(path.glob("*.lcmlog"))
    if not logs:
        raise FileNotFoundError(f"{path}: no .lcmlog in this folder")
    return logs[0]


def write_report(path: Path, rig_name: str | None = None) -> Path:
    path = Path(path)
    folder = path if path.is_dir() else path.parent
    results_file = folder / "results.json"
    results = json.loads(results_file.read_text()) if results_file.exists() else []
    rig_name = rig_name or (results[0]["rig"] if results else "powercube7")
    rig = load_rig(rig_name)
    series = load_run(find_log(path))
    figures = []
    for name, s in series.items():
        figures += task_figures(folder, rig, name, s)
    figures += ksom_figures(folder)
    md = [f"# Run report: {folder.name}", "", f"Rig `{rig_name}`."]
    if results:
        md += ["", "| " + " | ".join(title for _, title, _ in COLUMNS) + " |",
               "|" + "---|" * len(COLUMNS)]
        for r in results:
            md.append("| " + " | ".join(fmt(r.get(k), spec) for k, _, spec in COLUMNS) + " |")
        for r in results:
            paper = rig.tasks.get(r["task"], {}).get("paper")
            if paper:
                md.append(f"\n{r['task']} — paper (seed 1): " + ", ".join(f"{k} = {v}" for k, v in paper.items()))
            for problem in limit_violations(r):
                md.append(f"\n**LIMIT VIOLATION in {r['task']}: {problem}**")
            if r.get("steady_state_error_px") is not None:
                md.append(f"\n{r['task']}: steady-state error {r['steady_state_error_px']:.2f} px, rise time "
                          f"{fmt(r.get('rise_time_s'), '{:.2f}')} s, overshoot {fmt(r.get('overshoot_px'), '{:.2f}')} px")
    for title, file in figures:
        md += ["", f"## {title}", "", f"![{title}]({file.name})"]
    out = folder / "report.md"
    out.write_text("\n".join(md) + "\n")
    return out


def save(fig, folder: Path, name: str) -> Path:
    file = folder / name
    fig.tight_layout()
    fig.savefig(file, dpi=90)
    plt.close(fig)
    return file


def task_figures(folder: Path, rig, task: str, s) -> list[tuple[str, Path]]:
    out = []
    t_ee, ee = s.array("ee")
    _, tg = s.array("target_px")
    cams = [c.name for c in rig.cameras]
    if ee.size:
        fig, axes = plt.subplots(1, len(cams), figsize=(5 * len(cams), 4), squeeze=False)
        for i, (ax, cam) in enumerate(zip(axes[0], cams)):
            ax.plot(ee[:, 2 * i], ee[:, 2 * i + 1], label="end effector")
            if tg.size:
                ax.plot(tg[:, 2 * i], tg[:, 2 * i + 1], "--", label="target")
            _, ref = s.array("reference")
            if rig.name == "vertical2" and ref.size:
                origin = np.asarray(rig.image_frame["origin_px"])
                ax.plot(ref[:, 0] + origin[0], ref[:, 1] + origin[1], "--", label="reference")
            ax.set(title=f"{task}: camera {cam}", xlabel="u (px)", ylabel="v (px)")
            ax.invert_yaxis()
            ax.legend()
        out.append((f"{task}: image-space trajectory", save(fig, folder, f"{task}-image.png")))
    t_q, q = s.array("q")
    if q.size:
        fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
        for j in range(q.shape[1]):
            a1.plot(t_q, q[:, j], label=f"θ{j + 1}")
        _, qd = s.array("qd")
        for j in range(qd.shape[1]):
            a2.plot(t_q, qd[:, j], label=f"θ̇{j + 1}")
        a1.set(ylabel="joint angle (rad)", title=f"{task}: joints")
        a2.set(ylabel="joint velocity (rad/s)", xlabel="t (s)")
        a1.legend(ncol=4, fontsize=7)
        out.append((f"{task}: joint angles and velocities", save(fig, folder, f"{task}-joints.png")))
        if q.shape[1] >= 3:
            fig, ax = plt.subplots(figsize=(7, 3))
            ax.plot(t_q, q[:, 2])
            ax.set(xlabel="t (s)", ylabel="θ3 (rad)", title=f"{task}: joint 3")
            out.append((f"{task}: joint 3", save(fig, folder, f"{task}-joint3.png")))
    if ee.size and (tg.size or rig.name == "vertical2"):
        fig, ax = plt.subplots(figsize=(7, 3))
        if rig.name == "vertical2":
            t_ref, ref = s.array("reference")
            origin = np.asarray(rig.image_frame["origin_px"])
            x = ee - origin
            for k in range(2):
                ax.plot(t_ee, x[:, k], label=f"x{k + 1}")
                ax.step(t_ref, ref[:, k], "--", where="post", label=f"x{k + 1}*")
            ax.set(ylabel="px (centred)", title=f"{task}: response")
            name = "response"
            ax.legend(fontsize=7)
        else:
            t_err, err = s.array("error")
            ax.semilogy(t_err, err)
            ax.set(ylabel="|e| (px)", title=f"{task}: vision-space error")
            name = "error"
        ax.set(xlabel="t (s)")
        out.append((f"{task}: {name}", save(fig, folder, f"{task}-{name}.png")))
    _, tip = s.array("tip")
    _, tgt = s.array("target_m")
    if tip.size and rig.name == "powercube7":
        fig = plt.figure(figsize=(6, 5))
        ax = fig.add_subplot(projection="3d")
        ax.plot(tip[:, 0], tip[:, 1], tip[:, 2], label="end effector")
        ax.plot(tgt[:, 0], tgt[:, 1], tgt[:, 2], "--", label="target")
        ax.set(xlabel="x (m)", ylabel="y (m)", zlabel="z (m)", title=f"{task}: Cartesian path")
        ax.legend()
        out.append((f"{task}: Cartesian path", save(fig, folder, f"{task}-cartesian.png")))
    return out


def ksom_figures(folder: Path) -> list[tuple[str, Path]]:
    """Seed 1 Figs 3–5 from the CSVs of ksom_train --snapshots and ksom_analyze."""
    out = []
    ev = [f"ev{k}_re" for k in range(4)]
    file = folder / "ksom_training_eigenvalues.csv"
    if file.exists():
        d = np.genfromtxt(file, delimiter=",", names=True)
        fig, ax = plt.subplots(figsize=(7, 3.5))
        for c in ev:
            ax.plot(d["patterns"], d[c], ".", markersize=2, label=c.replace("_re", ""))
        ax.set(xlabel="training patterns", ylabel="Re λ", ylim=(-0.5, 2.0),
               title="Fig. 3: eigenvalues of J·W^-1/2·ΣhA at the centre node during training")
        ax.legend(fontsize=7)
        out.append(("KSOM eigenvalues during training (Fig. 3)", save(fig, folder, "ksom-fig3.png")))
    file = folder / "ksom_eigenvalues.csv"
    if file.exists():
        d = np.genfromtxt(file, delimiter=",", names=True)
        fig, ax = plt.subplots(figsize=(7, 3.5))
        for c in ev:
            ax.plot(np.arange(len(d)), d[c], ".", markersize=3, label=c.replace("_re", ""))
        ax.set(xlabel="node", ylabel="Re λ", ylim=(-0.5, 2.0), title="Fig. 4: eigenvalues at every node after training")
        ax.legend(fontsize=7)
        out.append(("KSOM eigenvalues at every node (Fig. 4)", save(fig, folder, "ksom-fig4.png")))
    file = folder / "ksom_centre_errors.csv"
    if file.exists():
        d = np.genfromtxt(file, delimiter=",", names=True)
        fig, ax = plt.subplots(figsize=(7, 3.5))
        ax.semilogy(np.arange(len(d)), d["fine_mm"], ".", markersize=3)
        ax.set(xlabel="node", ylabel="error (mm)", title="Fig. 5: positioning error at each node centre")
        out.append(("KSOM positioning error at the node centres (Fig. 5)", save(fig, folder, "ksom-fig5.png")))
    return out + ksom_diagnosis_figures(folder)


def ksom_diagnosis_figures(folder: Path) -> list[tuple[str, Path]]:
    """Issue 14's diagnosis curves (ksom_analyze --diagnose): per task, the paper-literal
    and the configured ksom law side by side. The model enters this analysis only."""
    out = []
    for task in ("line", "ellipse"):
        files = {law: folder / f"ksom_diagnosis_{task}_{law}.csv" for law in ("paper", "configured")}
        files = {law: f for law, f in files.items() if f.exists()}
        if not files:
            continue
        fig, axes = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
        for law, f in files.items():
            rows = [line for line in f.read_text().splitlines() if not line.startswith("#")]
            d = np.genfromtxt(rows, delimiter=",", names=True)
            t = d["t_s"]
            axes[0].semilogy(t, np.maximum(d["error_mm"], 1e-3), label=f"{law}")
            axes[1].plot(t, d["inverse_error_actual"], label=f"{law}: at the arm's θ")
            axes[1].plot(t, d["inverse_error_node"], "--", label=f"{law}: at the winner's θ_γ")
            axes[2].plot(t, d["drift_rad"], label=law)
            jumps = d["a_jump"] > 0
            axes[3].plot(t[jumps], d["a_jump"][jumps], ".", markersize=4, label=law)
        axes[0].set(ylabel="|tip − target| (mm)")
        axes[1].set(ylabel="‖LJ·Ā·P − P‖", ylim=(0, 1.0))
        axes[2].set(ylabel="‖θ − θ_map(u)‖ (rad)")
        axes[3].set(ylabel="‖ΔĀ‖/‖Ā‖ at winner changes", xlabel="t (s)")
        for ax in axes:
            ax.legend(fontsize=7)
        axes[0].set_title(f"{task}: error of the learnt inverse, null-space drift, jump of Ā (kinematic loop)")
        out.append((f"KSOM diagnosis, {task}: paper-literal vs configured law",
                    save(fig, folder, f"ksom-diagnosis-{task}.png")))
    return out
