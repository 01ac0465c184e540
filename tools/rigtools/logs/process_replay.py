"""Process replay (openpilot's idea on LCM's file provider): run a process
whose entry in orchestration/process_table.py has a `replay` (vision_proc, the
controller) lock-step on the inputs recorded in a log — it reads them through
`file://...?speed=0`, which never skips an event, and publishes into a second,
write-mode file instance — then compare its outputs with the outputs recorded
in the log, field by field with a tolerance."""
from __future__ import annotations

import json
import math
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import lcm

import rig
from rigcommon.config import RIG_NAMES, channel, load_rig

from ..orchestration import process_table
from ..messages import decode, read_log


@dataclass
class ReplayConfig:
    """One process's replay, from its entry in orchestration/process_table.py for one rig."""
    name: str
    argv: list[str]
    inputs: list[str]
    outputs: list[str]
    answers: Callable[[object], list[tuple[str, int]]]
    ignore: dict[str, set[str]] = field(default_factory=dict)  # wall-clock fields per output channel

    def answered(self, msg) -> list[tuple[str, int]]:
        """The (input channel, seq) pairs an output answers."""
        return self.answers(msg)


def replay_config(process: str, rig_name: str, law: str | None, model: str | None) -> ReplayConfig:
    p = process_table.entry(process)
    if p is None or p.replay is None:
        raise ValueError(f"{process} cannot be replayed (only {', '.join(process_table.replayable())})")
    rig_cfg = load_rig(rig_name)
    argv = p.argv(process_table.Settings(rig=rig_name, law=law, model=model))
    inputs = p.replay.inputs(rig_cfg)
    return ReplayConfig(p.name, argv, inputs=inputs, outputs=[channel(k) for k in p.replay.outputs],
                        answers=lambda msg: p.replay.answered(msg, inputs, rig_cfg),
                        ignore={channel(k): set(v) for k, v in p.replay.ignore.items()})


def recorded_model(log: Path) -> str:
    """The KSOM model the run used (the launcher's rig.json beside the log),
    else the cached model of the current config."""
    launch = log.parent / "rig.json"
    if launch.exists():
        argv = json.loads(launch.read_text())["processes"]["controller"]
        if "--model" in argv:
            return argv[argv.index("--model") + 1]
    from ..models import ensure_model
    return str(ensure_model(guess_rig(log)))


def guess_rig(log) -> str:
    """The configured rig whose arm has as many joints as the log's ARM_STATUS."""
    for event in read_log(log, channel("status")):
        n = rig.joint_status_t.decode(event.data).n
        matching = [name for name in RIG_NAMES if len(load_rig(name).joints) == n]
        if len(matching) != 1:
            raise ValueError(f"{log}: ARM_STATUS has {n} joints, which {'several' if matching else 'no'} "
                             "configured rigs have; pass --rig")
        return matching[0]
    raise ValueError(f"{log}: no ARM_STATUS to tell the rig from; pass --rig")


def guess_law(log) -> str:
    for event in read_log(log, channel("controller_status")):
        return rig.controller_status_t.decode(event.data).law
    raise ValueError(f"{log}: no CONTROLLER_STATUS to tell the law from; pass --law")


def first_heartbeat(events, name: str) -> int | None:
    """Log time of the process's first PROCESS_STATUS: it has subscribed by then."""
    for e in events:
        if e.channel == channel("process_status"):
            msg = decode(e.data)
            if msg is not None and msg.name == name:
                return e.timestamp
    return None


def select_inputs(events, outputs, config: ReplayConfig, started_at: int | None = None):
    """The recorded inputs the recorded process received: from its start (its
    first heartbeat, or its first answered input if that is earlier) to the
    last input it answered."""
    seq_index = {}
    for i, e in enumerate(events):
        msg = decode(e.data)
        if msg is not None and hasattr(msg, "seq"):
            seq_index.setdefault((e.channel, msg.seq), i)
    primary = [decode(e.data) for e in outputs if e.channel == config.outputs[0]]
    answered = [seq_index[a] for m in primary if m is not None for a in config.answered(m) if a in seq_index]
    if not answered:
        raise ValueError(f"the log holds no {config.outputs[0]} answering a recorded input")
    start, end = min(answered), max(answered)
    if started_at is not None:
        start = min(start, next((i for i, e in enumerate(events) if e.timestamp >= started_at), start))
    return events[start:end + 1]


def equal(a, b, tol: float) -> bool:
    if isinstance(a, float) or isinstance(b, float):
        if math.isnan(a) and math.isnan(b):
            return True
        return abs(a - b) <= tol * max(1.0, abs(a), abs(b))
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(equal(x, y, tol) for x, y in zip(a, b))
    return a == b


def compare(recorded, replayed, ignore: set[str], tol: float, ch: str) -> list[str]:
    diffs = []
    if len(recorded) != len(replayed):
        diffs.append(f"{ch}: {len(recorded)} messages recorded, {len(replayed)} replayed")
    for k, (a, b) in enumerate(zip(recorded, replayed)):
        if type(a) is not type(b):
            diffs.append(f"{ch}[{k}]: type {type(a).__name__} vs {type(b).__name__}")
            continue
        for slot in a.__slots__:
            if slot in ignore:
                continue
            va, vb = getattr(a, slot), getattr(b, slot)
            if not equal(va, vb, tol):
                diffs.append(f"{ch}[{k}] seq {getattr(a, 'seq', '?')}: {slot}: recorded {va!r} replayed {vb!r}")
    return diffs


def run_process_replay(args) -> int:
    log = Path(args.log)
    rig_name = args.rig or guess_rig(log)
    law = args.law or (guess_law(log) if args.process == "controller" else None)
    model = args.model or (recorded_model(log) if law == "ksom" else None)
    config = replay_config(args.process, rig_name, law, model)
    events = list(read_log(log))
    inputs = [e for e in events if e.channel in config.inputs]
    outputs = [e for e in events if e.channel in config.outputs]
    chosen = select_inputs(inputs, outputs, config, first_heartbeat(events, config.name))
    with tempfile.TemporaryDirectory(prefix="rig-replay-") as tmp:
        in_log, out_log = Path(tmp) / "in.lcmlog", Path(tmp) / "out.lcmlog"
        writer = lcm.EventLog(str(in_log), "w", overwrite=True)
        for e in chosen:
            writer.write_event(e.timestamp, e.channel, e.data)
        writer.close()
        argv = config.argv + ["--lcm-url", f"file://{in_log}?speed=0", "--publish-url", f"file://{out_log}?mode=w"]
        proc = subprocess.run(argv, capture_output=True, text=True, timeout=600)
        if proc.returncode != 0:
            print(f"rig replay: {config.name} exited with {proc.returncode}:\n{proc.stderr[-2000:]}", file=sys.stderr)
            return 2
        replayed = list(read_log(out_log)) if out_log.exists() else []
    total_diffs, counts = [], []
    for ch in config.outputs:
        rec = [decode(e.data) for e in outputs if e.channel == ch]
        rep = [decode(e.data) for e in replayed if e.channel == ch]
        rec = trim_to_replayed_span(rec, rep)
        counts.append(f"{ch} {len(rep)}")
        total_diffs += compare(rec, rep, config.ignore.get(ch, set()), args.tolerance, ch)
    print(f"rig replay: {config.name} ({rig_name}{', ' + law if law else ''}) on {len(chosen)} inputs: "
          f"replayed {', '.join(counts)}")
    if total_diffs:
        print(f"rig replay: MISMATCH ({len(total_diffs)} differences); the first ones:")
        for d in total_diffs[:20]:
            print("  " + d)
        return 1
    print("rig replay: outputs match the log")
    return 0


def trim_to_replayed_span(recorded: list, replayed: list) -> list:
    """Recorded outputs from the replay's first seq on (the live process may have
    published before the first recorded input, e.g. a first status)."""
    if not replayed or not recorded or not hasattr(replayed[0], "seq"):
        return recorded
    first = replayed[0].seq
    return [m for m in recorded if getattr(m, "seq", first) >= first]
