"""`rig`: one command, one subcommand per tool. Each subcommand module exposes
`add_arguments(parser)` and `run(args) -> int`; one with `PASS_THROUGH = True`
gets the arguments it does not know in `args.passed` (e.g. for pytest)."""
from __future__ import annotations

import argparse
import importlib
import sys

from rigcommon.config import ConfigError

# name -> (module, one-line help)
SUBCOMMANDS = {
    "run": ("rigtools.orchestration.launcher", "start the whole rig, run the paper's tasks, print results, write a report"),
    "run-distributed": ("rigtools.orchestration.distributed", "rig run over three network-namespace hosts (robot, vision, control)"),
    "up": ("rigtools.orchestration.launcher_up", "start the whole rig and keep it running until Ctrl-C"),
    "scenario": ("rigtools.scoring.scenario", "run the paper's tasks against a running rig"),
    "report": ("rigtools.scoring.report", "figures, report.md and report.html of a run folder or log"),
    "fk": ("rigtools.kinematics_cli", "forward kinematics of a robot: tip position (JSON)"),
    "project": ("rigtools.project_cli", "project a world point into a configured camera (JSON)"),
    "log": ("rigtools.logs.logger", "record LCM traffic to an event log, with metadata and sequence-gap counts"),
    "decompress": ("rigtools.logs.convert", "the plain LCM log of a compressed .lcmlog.zst (for lcm-logplayer)"),
    "compress": ("rigtools.logs.convert", "zstd-compress a plain LCM log into .lcmlog.zst (lossless)"),
    "export": ("rigtools.logs.export_mcap", "export a run folder or log to MCAP (Foxglove, PlotJuggler)"),
    "clean": ("rigtools.logs.clean", "delete old run folders, keeping the newest N"),
    "spy": ("rigtools.monitor.spy", "terminal monitor: rate, jitter, bandwidth, gaps and fields of every channel"),
    "replay": ("rigtools.logs.replay", "publish a log (speed, channels, offsets, loop), or process-replay one process"),
    "reproduce": ("rigtools.scoring.reproduce", "both papers' experiments from a clean state; writes reproduction/REPORT.md"),
    "faults": ("rigtools.faults", "run the fault-injection suite (tests/faults), write docs/FAULTS.md"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="rig", description="The LCM visual-servoing rig.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, (module, text) in SUBCOMMANDS.items():
        p = sub.add_parser(name, help=text, description=text)
        p.set_defaults(module=module)
        importlib.import_module(module).add_arguments(p)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args, passed = parser.parse_known_args(argv)
    if passed and not getattr(importlib.import_module(args.module), "PASS_THROUGH", False):
        parser.error(f"unrecognized arguments: {' '.join(passed)}")
    args.passed = passed
    try:
        return importlib.import_module(args.module).run(args)
    except ConfigError as exc:
        print(f"rig {args.command}: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
