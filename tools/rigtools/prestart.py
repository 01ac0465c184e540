"""Checks `rig run` / `rig up` make before starting any process: every
process's configuration loads with that process's own loader, and the
controller accepts its KSOM model. A failure raises ConfigError naming the
file and the problem; nothing has been started and no run folder exists."""
from __future__ import annotations

import subprocess
from pathlib import Path

from rigcommon.config import ConfigError, config_dir, lcm_url, load_rig, process_config

CHECK_TIMEOUT_S = 60.0


def check_configs(args) -> None:
    """sim_arm's and arm_bridge's settings (in-process, their loaders), vision_proc's (--check)."""
    from arm_bridge.safety import Settings
    from sim_arm.simulator import SimSettings
    rig_cfg = load_rig(args.rig)
    Settings.from_config(process_config("bridge", rig_cfg.name), str(config_dir() / "bridge.yaml"))
    SimSettings.from_config(process_config("sim", rig_cfg.name), str(config_dir() / "sim.yaml"))
    lcm_url(args.lcm_url)
    _run_check(_argv(args, None, "vision_proc"))


def check_controller(args, model: Path | None) -> None:
    """The controller loads its settings and the model exactly as it will run (--check)."""
    _run_check(_argv(args, model, "controller"))


def _argv(args, model: Path | None, name: str) -> list[str]:
    from .launcher import process_specs
    return process_specs(args, Path("/nonexistent-run-dir"), model)[name].argv + ["--check"]


def _run_check(argv: list[str]) -> None:
    try:
        out = subprocess.run(argv, capture_output=True, text=True, timeout=CHECK_TIMEOUT_S)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise ConfigError(f"cannot check {argv[0]}: {exc}") from None
    if out.returncode != 0:
        detail = (out.stderr or out.stdout).strip() or f"exit status {out.returncode}"
        raise ConfigError(f"{Path(argv[0]).name} refuses its configuration, nothing started:\n    {detail}")
