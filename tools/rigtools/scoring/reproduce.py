"""rig reproduce: both papers' experiments from a clean state, one command.

Trains the minimum-norm and the weighted KSOM, runs seed 1's three tasks with
ksom (both weightings, the configured and the paper-literal law), ibvs-global
and ibvs-local, three random lines and three random positionings inside
Table 2 (the kinematic study's, `ksom_experiment --print-tasks`) with ksom
(both maps) and ibvs-global-ff, seed 2's two square waves with pd-rbf and pd,
runs ksom_analyze and the kinematic study of five training seeds per map,
and writes reproduction/REPORT.md: every figure regenerated, and the
paper-vs-rig table with each goal shown as met or missed, and the same as the
self-contained REPORT.html. Only the newest run folder of each experiment is
kept under build/reproduction-runs/, with its logs compressed (the LCM log as
the logger wrote it, .lcmlog.zst; can.log gzipped, which python-can reads)."""
from __future__ import annotations

import gzip
import json
import shutil
import subprocess
import time
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

from rigcommon.config import REPO_ROOT, load_rig, process_config
from rigcommon.parent_death import die_with_parent

from .. import models
from . import seed_spread
from .reproduce_report import RANDOM_TASKS, timing_valid, write_report

RIG = str(REPO_ROOT / ".venv" / "bin" / "rig")
# The kinematic study's random tasks (its one definition), written as a task file.
KSOM_EXPERIMENT = REPO_ROOT / "build" / "controller_cpp" / "ksom_experiment"


@dataclass
class Experiment:
    label: str          # folder name under reproduction/
    rig: str
    law: str
    weighting: str | None = None
    feed_forward: bool | None = None     # None: as config/controller.yaml says
    ksom_paper: bool = False             # the paper-literal ksom law (rig run --ksom-paper)
    random_tasks: bool = False           # the random tasks of RANDOM_TASKS (rig run --tasks) instead of the paper's

    def argv(self, model: Path | None, runs: Path, task_file: Path | None = None) -> list[str]:
        tasks = ["--tasks", str(task_file)] if self.random_tasks else ["--task", "all"]
        a = [RIG, "run", "--rig", self.rig, "--law", self.law, *tasks, "--runs-dir", str(runs)]
        if model is not None:
            a += ["--model", str(model)]
        if self.feed_forward is not None:
            a.append("--feed-forward" if self.feed_forward else "--no-feed-forward")
        return a + (["--ksom-paper"] if self.ksom_paper else [])


EXPERIMENTS = [
    # the configured ksom law (what make run uses) and the paper-literal one, both maps
    Experiment("ksom-min-norm", "powercube7", "ksom", "min-norm"),
    Experiment("ksom-weighted", "powercube7", "ksom", "weighted"),
    Experiment("ksom-paper-min-norm", "powercube7", "ksom", "min-norm", ksom_paper=True),
    Experiment("ksom-paper-weighted", "powercube7", "ksom", "weighted", ksom_paper=True),
    Experiment("ibvs-global", "powercube7", "ibvs-global", feed_forward=False),
    Experiment("ibvs-global-ff", "powercube7", "ibvs-global", feed_forward=True),
    Experiment("ibvs-local", "powercube7", "ibvs-local", feed_forward=False),
    # issue 14: the same laws on three lines and three positionings drawn inside Table 2
    Experiment("random-ksom-min-norm", "powercube7", "ksom", "min-norm", random_tasks=True),
    Experiment("random-ksom-weighted", "powercube7", "ksom", "weighted", random_tasks=True),
    Experiment("random-ibvs-global-ff", "powercube7", "ibvs-global", feed_forward=True, random_tasks=True),
    Experiment("vertical2-pd-rbf", "vertical2", "pd-rbf"),
    Experiment("vertical2-pd", "vertical2", "pd"),
]


def add_arguments(parser) -> None:
    parser.add_argument("--out", default=str(REPO_ROOT / "reproduction"), help="report folder")
    parser.add_argument("--only", action="append", metavar="LABEL",
                        help="run only these experiments (" + ", ".join(e.label for e in EXPERIMENTS) + ")")
    parser.add_argument("--reuse-models", action="store_true", help="use cached KSOM models instead of retraining")


def say(text: str) -> None:
    print(f"reproduce: {text}", flush=True)


def train(weighting: str, reuse: bool, paper: bool = False) -> tuple[Path, float]:
    path = models.model_path("powercube7", weighting, paper)
    if not reuse:
        path.unlink(missing_ok=True)
    t0 = time.monotonic()
    path = models.ensure_model("powercube7", say, weighting, paper)
    return path, time.monotonic() - t0


def keep_compressed(label_runs: Path, keep: int = 1) -> None:
    """The newest `keep` run folders of an experiment only, with compressed logs only."""
    from ..logs.clean import prune
    from ..logs.logfile import compress
    if not label_runs.is_dir():
        return
    prune(label_runs, keep=keep)
    for run_dir in label_runs.iterdir():
        if not run_dir.is_dir() or run_dir.is_symlink():
            continue
        for plain in run_dir.glob("*.lcmlog"):      # a log recorded --raw, or by an older rig
            compress(plain, plain.with_name(plain.name + ".zst"))
            plain.unlink()
        can_log = run_dir / "can.log"
        if can_log.exists():
            with open(can_log, "rb") as src, gzip.open(str(can_log) + ".gz", "wb") as dst:
                shutil.copyfileobj(src, dst)
            can_log.unlink()


def write_random_tasks(out: Path) -> Path:
    path = out / RANDOM_TASKS
    path.write_text(subprocess.run([str(KSOM_EXPERIMENT), "--print-tasks"], check=True, capture_output=True,
                                   text=True, preexec_fn=die_with_parent).stdout)
    return path


def not_real_time(results_json: Path) -> list[str]:
    """The scored windows of a run whose timing check failed, each with its first reason."""
    if not results_json.exists():
        return []
    return [f"{r['task']}: {r['timing']['invalid_reasons'][0]}" for r in json.loads(results_json.read_text())
            if not timing_valid(r)]


@dataclass
class Attempt:
    exit: int
    invalid: list[str]      # scored windows not real-time (completed runs)
    reason: str             # the run's last `rig:` line (failed runs)
    run_dir: Path
    seconds: float


def kept_attempt(attempts: list[Attempt]) -> tuple[Attempt | None, str]:
    """The attempt whose results the report keeps (the newest that completed) and what the
    report says of the others."""
    completed = [a for a in attempts if a.exit == 0]
    kept = completed[-1] if completed else None
    notes = []
    for n, a in enumerate(attempts, 1):
        if a is kept:
            continue
        if a.exit == 0:
            notes.append(f"windows not real-time: {'; '.join(a.invalid)}")
        else:
            notes.append(f"attempt {n} failed (exit {a.exit}): {a.reason[5:][:100]}")
    if kept is not None and kept is not attempts[-1]:
        notes.append(f"attempt {attempts.index(kept) + 1} kept")
    return kept, "; ".join(notes)[:200]


def run_experiment(e: Experiment, model: Path | None, out: Path, runs: Path, attempts: int = 2,
                   task_file: Path | None = None) -> dict:
    """One `rig run`; a failed run (e.g. a bridge FAULT on a loaded machine), or
    one with a scored window that was not real-time (the simulator behind the
    wall clock, a camera below 90 %, a machine stall: results.json's timing), is
    retried once, and the report says so. When the retry fails where an earlier
    attempt completed, the report keeps the earlier attempt's results (its
    windows marked as they were) and its run folder."""
    argv = e.argv(model, runs / e.label, task_file)
    folder = out / e.label
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    done: list[Attempt] = []
    for attempt in range(1, attempts + 1):
        say(f"{e.label}: {' '.join(a.replace(str(REPO_ROOT) + '/', '') for a in argv)}")
        t0 = time.monotonic()
        proc = subprocess.run(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                              preexec_fn=die_with_parent)   # a stopped reproduce leaves no rig running
        (folder / f"output-attempt-{attempt}.txt").write_text(proc.stdout)
        run_dir = (runs / e.label / "latest").resolve()
        # this attempt's folder, and a completed one before it while it may still be the one kept
        keep_compressed(runs / e.label, keep=2 if any(a.exit == 0 for a in done) else 1)
        reason = next((line for line in reversed(proc.stdout.splitlines()) if line.startswith("rig: ")
                       and not line.startswith(("rig: stopped", "rig: stopping"))), "")
        invalid = not_real_time(run_dir / "results.json") if proc.returncode == 0 else []
        done.append(Attempt(proc.returncode, invalid, reason, run_dir, time.monotonic() - t0))
        if proc.returncode == 0 and not invalid:
            break
        if attempt < attempts:
            say(f"{e.label}: " + (f"windows not real-time ({'; '.join(invalid)})" if proc.returncode == 0 else
                                  f"FAILED (exit {proc.returncode}): {reason}") + ": run again")
    kept, note = kept_attempt(done)
    used = kept or done[-1]
    entry = {"label": e.label, "rig": e.rig, "law": e.law, "weighting": e.weighting, "feed_forward": e.feed_forward,
             "command": " ".join(argv[1:]), "results": [], "attempts": len(done), "exit": used.exit,
             "seconds": used.seconds, "log": str(used.run_dir / "rig.lcmlog.zst")}
    if note:
        entry["first_failure"] = note
    (folder / f"output-attempt-{done.index(used) + 1}.txt").rename(folder / "output.txt")
    if kept is None:
        say(f"{e.label} FAILED (exit {used.exit}): {used.reason}; see {folder / 'output.txt'}")
        return entry
    if (kept.run_dir / "results.json").exists():
        entry["results"] = json.loads((kept.run_dir / "results.json").read_text())
    for png in kept.run_dir.glob("*.png"):
        if not png.name.startswith("ksom-fig"):     # the KSOM figures are in ksom-analysis-*/
            shutil.copy(png, folder / png.name)
    if kept is done[-1]:
        keep_compressed(runs / e.label, keep=1)
    else:
        say(f"{e.label}: {note}; its run folder {kept.run_dir} stays beside the failed retry's")
    return entry


def run(args) -> int:
    out = Path(args.out)
    runs = REPO_ROOT / "build" / "reproduction-runs"
    started, t0 = datetime.now(timezone.utc), time.monotonic()
    out.mkdir(parents=True, exist_ok=True)
    selected = [e for e in EXPERIMENTS if not args.only or e.label in args.only]
    trained = {}
    # the configured law's maps (polished when the config says so) and, for the paper-literal
    # law, the paper's training alone
    for weighting, paper in sorted({(e.weighting, e.ksom_paper) for e in selected if e.weighting}):
        variant = models.variant_name(weighting, paper)
        path, seconds = train(weighting, args.reuse_models, paper)
        trained[variant] = {"model": path, "seconds": seconds}
        folder = out / f"ksom-analysis-{variant}"
        folder.mkdir(exist_ok=True)
        models.analyze(path, "powercube7", folder)
        # Issue 14's diagnosis curves of this model (kinematic loop; the model only in the analysis).
        subprocess.run([str(models.KSOM_ANALYZE), "--rig", "powercube7", "--model", str(path),
                        "--eigenvalues", str(folder / "ksom_eigenvalues.csv"),
                        "--errors", str(folder / "ksom_centre_errors.csv"), "--diagnose", str(folder)],
                       check=True, stdout=subprocess.DEVNULL, preexec_fn=die_with_parent)
        say(f"{variant} KSOM: {path.name} ({seconds:.1f} s), ksom_analyze → {folder}")
    (out / seed_spread.STUDY_FILE).unlink(missing_ok=True)      # nothing carried over from an earlier run
    if any(e.law == "ksom" for e in selected):
        t_study = time.monotonic()
        say(f"training seeds 1-{seed_spread.SEEDS} of both maps in the kinematic study (ksom_experiment)")
        seed_spread.run_study(KSOM_EXPERIMENT, out)
        say(f"kinematic study: {time.monotonic() - t_study:.0f} s")
    task_file = write_random_tasks(out) if any(e.random_tasks for e in selected) else None
    entries = [run_experiment(e, trained[models.variant_name(e.weighting, e.ksom_paper)]["model"] if e.weighting
                              else None, out, runs, task_file=task_file)
               for e in selected]
    kp = float(process_config("controller", "powercube7")["kp"])
    report = write_report(out, entries, trained, load_rig("powercube7"), kp, started, time.monotonic() - t0)
    say(f"wrote {report} in {(time.monotonic() - t0) / 60:.1f} min")
    return 0 if all(e["exit"] == 0 for e in entries) else 1

