"""KSOM models for the controller, trained on demand and cached by the hash of
everything they depend on (rig description and controller settings)."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from rigcommon.config import REPO_ROOT, config_dir, fnv1a64, rig_file
from rigcommon.parent_death import die_with_parent

MODELS = REPO_ROOT / "build" / "models"
KSOM_TRAIN = REPO_ROOT / "build" / "controller_cpp" / "ksom_train"
KSOM_ANALYZE = REPO_ROOT / "build" / "controller_cpp" / "ksom_analyze"
# Seed 1: W = I gives the minimum-norm map, W = diag(1, 1, 100, 1, 1, 1) restrains joint 3.
WEIGHTINGS = {"min-norm": ["--weights", "1,1,1,1,1,1"], "weighted": ["--weights", "1,1,100,1,1,1"]}


def snapshots_of(model: Path) -> Path:
    """Seed 1 Fig. 3 data written while training: eigenvalues at the centre node."""
    return model.with_suffix(".fig3.csv")


def analyze(model: Path, rig_name: str, folder: Path) -> None:
    """Seed 1 Figs. 3–5 as CSV into `folder` (for rig report)."""
    subprocess.run([str(KSOM_ANALYZE), "--rig", rig_name, "--model", str(model),
                    "--eigenvalues", str(folder / "ksom_eigenvalues.csv"),
                    "--errors", str(folder / "ksom_centre_errors.csv")],
                   check=True, stdout=subprocess.DEVNULL, preexec_fn=die_with_parent)
    if snapshots_of(model).exists():
        (folder / "ksom_training_eigenvalues.csv").write_bytes(snapshots_of(model).read_bytes())


def variant_name(weighting: str, paper: bool) -> str:
    """min-norm, weighted; with `-paper` for the paper's training alone (ksom_train --no-polish)."""
    return weighting + ("-paper" if paper else "")


def model_key(rig_name: str, weighting: str = "min-norm", paper: bool = False) -> str:
    data = (rig_file(rig_name).read_bytes() + (config_dir() / "controller.yaml").read_bytes()
            + variant_name(weighting, paper).encode())
    return f"{fnv1a64(data):016x}"


def model_path(rig_name: str, weighting: str = "min-norm", paper: bool = False) -> Path:
    """Where the model matching the current config is cached."""
    name = variant_name(weighting, paper)
    return MODELS / f"ksom-{rig_name}-{name}-{model_key(rig_name, weighting, paper)}.ksom"


def ensure_model(rig_name: str, say=print, weighting: str = "min-norm", paper: bool = False) -> Path:
    """Path of a model matching the current config, training it if needed. paper: the
    paper's training alone (the map the paper-literal law is judged with)."""
    MODELS.mkdir(parents=True, exist_ok=True)
    path = model_path(rig_name, weighting, paper)
    if path.exists():
        return path
    say(f"training a {variant_name(weighting, paper)} KSOM for {rig_name} (cached as {path.name})")
    tmp = path.with_suffix(".part")
    cmd = [str(KSOM_TRAIN), "--rig", rig_name, "--out", str(tmp), "--snapshots", str(snapshots_of(path)),
           *WEIGHTINGS[weighting], *(["--no-polish"] if paper else [])]
    result = subprocess.run(cmd, stdout=sys.stdout, stderr=sys.stderr, preexec_fn=die_with_parent)
    if result.returncode != 0:
        raise RuntimeError(f"ksom_train failed ({result.returncode}): {' '.join(cmd)}")
    tmp.rename(path)
    return path
