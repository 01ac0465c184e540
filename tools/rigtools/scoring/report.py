"""rig report RUN_DIR|LOG: the papers' figures (PNG) from a run's log,
report.md with the results beside the paper's numbers, the run's settings,
the limit and lateness checks and links to the log and MCAP file, the same
as one self-contained report.html (figures embedded), and runs/index.html
of every run. The log may be plain or compressed."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import rig as rigmsg

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from rigcommon.config import load_rig  # noqa: E402

from .html_report import write_html, write_index  # noqa: E402
from ..logs.logfile import resolve_log, sidecar  # noqa: E402
from ..messages import decode, read_log  # noqa: E402
from .run_log import load_run  # noqa: E402
from .results import COLUMNS, fmt, legend, limit_violations  # noqa: E402

# Which result each of the paper's numbers is compared with.
PAPER_KEYS = {"final_error_px": ("final_error_px", "final error (px)"),
              "rms_mm_min_norm": ("rms_error_mm", "r.m.s. error (mm), minimum-norm map"),
              "rms_mm_weighted": ("rms_error_mm", "r.m.s. error (mm), weighted map"),
              "rms_px_min_norm": ("rms_error_px", "r.m.s. error (px), minimum-norm map"),
              "rms_px_weighted": ("rms_error_px", "r.m.s. error (px), weighted map")}


def add_arguments(parser) -> None:
    parser.add_argument("run", help="run folder (runs/<time>) or a log (.lcmlog or .lcmlog.zst)")
    parser.add_argument("--rig", help="rig of the log (default: from results.json, else powercube7)")
    parser.add_argument("--mcap", action="store_true", help="also export the log to rig.mcap in the run folder")


def run(args) -> int:
    path = Path(args.run)
    if not path.exists():
        print(f"rig report: {path}: no such run folder or log", file=sys.stderr)
        return 2
    out = write_report(path, args.rig, mcap=args.mcap)
    print(out)
    print(out.with_suffix(".html"))
    return 0


def find_log(path: Path) -> Path:
    return resolve_log(path)


def paper_table(results: list[dict], rig) -> list[str]:
    rows = []
    for r in results:
        for key, value in rig.tasks.get(r["task"], {}).get("paper", {}).items():
            ours, name = PAPER_KEYS.get(key, (key, key))
            rows.append(f"| {r['task']} | {name} | {fmt(r.get(ours), '{:.3f}')} | {value} |")
        if r.get("steady_state_error_px") is not None:
            for key, name in (("steady_state_error_px", "steady-state error (px)"), ("rise_time_s", "rise time (s)"),
                              ("overshoot_px", "overshoot (px)")):
                rows.append(f"| {r['task']} | {name} | {fmt(r.get(key), '{:.2f}')} | "
                            f"{'PD leaves an offset that the RBF term removes' if key == 'steady_state_error_px' else '—'} |")
    if not rows:
        return []
    return ["## Rig vs paper", "", "| task | figure | this run | paper |", "|---|---|---|---|", *rows, ""]


def settings(folder: Path, log: Path, rig_name: str) -> list[str]:
    md = ["## Settings", "", f"* rig `{rig_name}`"]
    launch = folder / "rig.json"
    if launch.exists():
        info = json.loads(launch.read_text())
        md.append(f"* command: `{' '.join(Path(a).name if i == 0 else a for i, a in enumerate(info['command']))}`")
        for name, argv in info.get("processes", {}).items():
            md.append(f"* {name}: `{' '.join(argv)}`")
    meta_file = sidecar(log)
    if meta_file.exists():
        meta = json.loads(meta_file.read_text())
        md += [f"* git revision `{meta.get('git_revision', '?')}`, config hash "
               + ", ".join(f"{k} `{v}`" for k, v in meta.get("config_hash", {}).items()),
               f"* LCM URL `{meta.get('lcm_url', '?')}`, log compression: {meta.get('compression', 'none')}",
               f"* recorded {meta.get('started', '?')} – {meta.get('stopped', '?')}"]
    return md + [""]


def percentile(values: list[float], q: float) -> float | None:
    return float(np.percentile(values, q)) if values else None


def lateness(log: Path, camera_channels: list[str]) -> dict:
    """Delays through the pipeline on the logger's clock (one receive clock, so
    no clock offsets): camera frame → VISION_FEATURES → the first ARM_COMMAND
    that used those features; and the bridge's rejection counters."""
    frames, feature_at, frame_to_feat, feat_to_cmd, answered = {}, {}, [], [], set()
    bridge = {}
    for e in read_log(log, "CAMERA.*|VISION_FEATURES|ARM_COMMAND|PROCESS_STATUS"):
        if e.channel.startswith("CAMERA"):
            # seq and the stamp only: the 230 kB of pixels need no decoding
            frames[(e.channel, int.from_bytes(e.data[16:24], "big", signed=True))] = e.timestamp
            continue
        msg = decode(e.data)
        if isinstance(msg, rigmsg.vision_features_t):
            feature_at[msg.seq] = e.timestamp
            seen = [frames.get((ch, s)) for ch, s in zip(camera_channels, msg.source_seq) if s >= 0]
            seen = [t for t in seen if t is not None]
            if seen:
                frame_to_feat.append((e.timestamp - max(seen)) / 1e3)
        elif isinstance(msg, rigmsg.joint_command_t):
            s = msg.features_seq
            if s in feature_at and s not in answered:
                answered.add(s)
                feat_to_cmd.append((e.timestamp - feature_at[s]) / 1e3)
        elif isinstance(msg, rigmsg.process_status_t) and msg.name == "arm_bridge":
            bridge = dict(zip(msg.counter_name, msg.counter_value))
    return {"frame_to_features_ms": frame_to_feat, "features_to_command_ms": feat_to_cmd,
            "rejected": {k: v for k, v in bridge.items() if k.startswith("rejected_") and v}}


def checks(results: list[dict], log: Path, rig) -> list[str]:
    md = ["## Limit and lateness checks", "", "| check | measured | bound | result |", "|---|---|---|---|"]

    def row(name, measured, bound, ok):
        md.append(f"| {name} | {measured} | {bound} | {'—' if ok is None else 'ok' if ok else '**FAILED**'} |")

    for r in results:
        margin, speed = r.get("min_joint_limit_margin_rad"), r.get("max_joint_speed_ratio")
        row(f"{r['task']}: joint-limit margin", fmt(margin, "{:.3f} rad"), "> 0", None if margin is None else margin > 0)
        row(f"{r['task']}: joint speed / Table 1 limit", fmt(speed, "{:.2f}"), "≤ 1", None if speed is None else speed <= 1)
        lost = {k: v for k, v in r.get("messages_lost", {}).items() if v}
        row(f"{r['task']}: messages lost (sequence gaps)", ", ".join(f"{k} {v}" for k, v in lost.items()) or "none",
            "none", not lost)
    late = lateness(log, [c.channel for c in rig.cameras])
    period_ms = 1e3 / max(c.rate_hz for c in rig.cameras) if rig.cameras and hasattr(rig.cameras[0], "rate_hz")         else None
    for key, name in (("frame_to_features_ms", "camera frame → VISION_FEATURES (logger clock)"),
                      ("features_to_command_ms", "VISION_FEATURES → ARM_COMMAND (logger clock)")):
        v = late[key]
        p99 = percentile(v, 99)
        measured = "no samples" if not v else (f"median {percentile(v, 50):.2f} ms, p99 {p99:.2f} ms, "
                                               f"max {max(v):.2f} ms ({len(v)})")
        bound = f"p99 ≤ one frame ({period_ms:.1f} ms)" if period_ms else "—"
        row(name, measured, bound, None if not v or not period_ms else p99 <= period_ms)
    rejected = late["rejected"]
    row("commands the bridge rejected", ", ".join(f"{k[9:]} {v}" for k, v in rejected.items()) or "none",
        "reported (start guard and stale ones are by design)", None)
    meta_file = sidecar(log)
    if meta_file.exists():
        lost = {k: v for k, v in json.loads(meta_file.read_text()).get("lost", {}).items() if v}
        row("whole log: sequence gaps per channel", ", ".join(f"{k} {v}" for k, v in lost.items()) or "none",
            "none", not lost)
    return md + [""]


def files(folder: Path, log: Path) -> list[str]:
    md = ["## Files", ""]
    md.append(f"* LCM log: [{log.name}]({log.name}) ({log.stat().st_size / 1e6:.1f} MB"
              + (", zstd-compressed: `rig decompress` or `zstd -d` gives the plain log for lcm-logplayer)"
                 if log.name.endswith(".zst") else ")"))
    mcaps = sorted(folder.glob("*.mcap"))
    for m in mcaps:
        md.append(f"* MCAP for Foxglove / PlotJuggler: [{m.name}]({m.name}) ({m.stat().st_size / 1e6:.1f} MB)")
    if not mcaps:
        md.append(f"* MCAP for Foxglove / PlotJuggler: not exported yet — `rig export {folder} --mcap "
                  f"{folder / 'rig.mcap'}` (or `rig report --mcap`)")
    for name in ("results.json", "report.md", "can.log"):
        if (folder / name).exists():
            md.append(f"* [{name}]({name})")
    return md + [""]


def write_report(path: Path, rig_name: str | None = None, mcap: bool = False) -> Path:
    """report.md and report.html of a run folder (or of the folder of a log);
    also runs/index.html when the folder is a run folder."""
    path = Path(path)
    folder = path if path.is_dir() else path.parent
    log = resolve_log(path)
    results_file = folder / "results.json"
    results = json.loads(results_file.read_text()) if results_file.exists() else []
    rig_name = rig_name or (results[0]["rig"] if results else "powercube7")
    rig = load_rig(rig_name)
    if mcap:
        from ..logs.export_mcap import export
        export(log, folder / "rig.mcap", rig_name)
    series = load_run(log)
    figures = []
    for name, s in series.items():
        figures += task_figures(folder, rig, name, s)
    figures += ksom_figures(folder)
    md = [f"# Run report: {folder.name}", "", f"Rig `{rig_name}`, log `{log.name}`.", ""]
    if results:
        md += ["## Results", "", "| " + " | ".join(title for _, title, _ in COLUMNS) + " |",
               "|" + "---|" * len(COLUMNS)]
        for r in results:
            md.append("| " + " | ".join(fmt(r.get(k), spec) for k, _, spec in COLUMNS) + " |")
        md += ["", *(f"Controller: {d}." for d in sorted({r["law_detail"] for r in results if r.get("law_detail")}))]
        md += ["", "What the figures mean:", ""] + [f"* {line}" for line in legend(results)]
        for r in results:
            for problem in limit_violations(r):
                md.append(f"\n**LIMIT VIOLATION in {r['task']}: {problem}**")
        md.append("")
    else:
        md += ["No results.json in this folder (the run failed or stopped early): figures from the log only.", ""]
    md += paper_table(results, rig) + checks(results, log, rig) + settings(folder, log, rig_name) + files(folder, log)
    md += ["## Figures"]
    for title, file in figures:
        md += ["", f"### {title}", "", f"![{title}]({file.name})"]
    out = folder / "report.md"
    out.write_text("\n".join(md) + "\n")
    write_html(out, folder / "report.html", f"Run report: {folder.name}")
    from ..logs.clean import RUN_NAME
    if RUN_NAME.fullmatch(folder.name):
        write_index(folder.parent)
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
