"""Checks `rig run` / `rig up` make before starting any process: every
process's configuration loads with that process's own loader (the `check` of
its entry in process_table.py), and the controller accepts its KSOM model. A
failure raises ConfigError naming the file and the problem; nothing has been
started and no run folder exists."""
from __future__ import annotations

import re
import subprocess
from pathlib import Path

from rigcommon.config import ConfigError, lcm_url

from . import process_table

CHECK_TIMEOUT_S = 60.0


def check_configs(args) -> None:
    """Every check that needs no model: in-process loaders (sim_arm, arm_bridge),
    then the processes that check themselves (vision_proc --check)."""
    _check(args, None, needs_model=False)


def check_controller(args, model: Path | None) -> str:
    """The checks that need the model it will use (the controller --check); returns what the
    controller says it will run ("law ksom (Kp 6 s^-1, feed-forward), continuous map ...")."""
    said = _check(args, model, needs_model=True)
    return next((m.group(1) for line in said if (m := CONTROLLER_SAYS.search(line))), "")


CONTROLLER_SAYS = re.compile(r"^controller: configuration of rig \S+, (law .*) is fine$")


def _check(args, model: Path | None, needs_model: bool) -> list[str]:
    procs = [p for p in process_table.for_rig(args.rig) if p.check is not None and p.check.needs_model == needs_model]
    for p in procs:
        if p.check.load is not None:
            p.check.load(args.rig)
    if not needs_model:
        lcm_url(args.lcm_url)
    said = []
    for p in procs:
        if p.check.flag is not None:
            said += _run_check(_argv(args, model, p)).splitlines()
    return said


def _argv(args, model: Path | None, p: process_table.Process) -> list[str]:
    """The process's argv as the launcher will run it, plus its check flag."""
    settings = process_table.Settings.of(args, Path("/nonexistent-run-dir"), model)
    return process_table.command(p, settings, process_table.hosts_of(args)) + [p.check.flag]


def _run_check(argv: list[str]) -> str:
    try:
        out = subprocess.run(argv, capture_output=True, text=True, timeout=CHECK_TIMEOUT_S)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise ConfigError(f"cannot check {argv[0]}: {exc}") from None
    if out.returncode != 0:
        detail = (out.stderr or out.stdout).strip() or f"exit status {out.returncode}"
        raise ConfigError(f"{Path(argv[0]).name} refuses its configuration, nothing started:\n    {detail}")
    return out.stdout
