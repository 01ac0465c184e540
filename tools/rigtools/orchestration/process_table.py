"""The rig's processes, declared once (openpilot's selfdrive/manager/process_config.py).

One `Process` per program: its argv from the run's settings, the rig kinds it
runs for, what it waits for before it starts, its stop ranks, its real-time
class, its host in `rig run-distributed` and, for process replay, the LCM
channels it reads and publishes. `rig run` / `rig up` (launcher.py), the
pre-start checks (prestart.py), `rig run-distributed` (distributed.py),
`rig replay --process` (logs/process_replay.py) and the tests all read PROCESSES.

Adding a process is one entry in PROCESSES: the launcher starts it in table
order, waits for it to say RUNNING on PROCESS_STATUS (every process does;
`after_start_guard` delays the start until the bridge's start guard has
passed), stops it by rank, starts it under `chrt` at the priority
config/realtime.yaml gives its `realtime` name, runs it on its `host` in a
distributed run, checks its configuration first when it has a `check`, and
offers it to `rig replay --process` when it has a `replay`.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import rig as msgs
from rigcommon import realtime
from rigcommon.config import REPO_ROOT, channel, config_dir, load_rig, process_config

from .procs import ManagedProcess

VENV_BIN = REPO_ROOT / ".venv" / "bin"
BUILD = REPO_ROOT / "build"

# rig run-distributed: its hosts, in address order (10.77.0.1, .2, .3), and the launcher's own.
HOSTS = ("robot", "vision", "control")
LAUNCHER_HOST = "control"
EVERY_REMOTE_HOST = "*"     # a Process.host: one instance on each host but the launcher's, distributed runs only


@dataclass(frozen=True)
class Settings:
    """What a process's argv is built from: the run's options (`rig run`'s
    args), its folder and model, and for a per-host process its host."""
    rig: str
    law: str | None = None
    run_dir: Path | None = None             # None: a run without a folder (process replay)
    model: Path | str | None = None
    lcm_url: str | None = None
    feed_forward: bool | None = None        # None: config/controller.yaml decides
    ksom_paper: bool = False                # the paper-literal ksom law (controller --ksom-paper)
    learn: Path | str | None = None         # ksom: refine the map on-line into this new model file
    sim_can_loss: float = 0.0
    host: str | None = None

    @classmethod
    def of(cls, args, run_dir: Path, model: Path | None, host: str | None = None) -> "Settings":
        return cls(rig=args.rig, law=getattr(args, "law", None), run_dir=Path(run_dir), model=model,
                   lcm_url=getattr(args, "lcm_url", None), feed_forward=getattr(args, "feed_forward", None),
                   ksom_paper=bool(getattr(args, "ksom_paper", False)),
                   learn=getattr(args, "learn", None), sim_can_loss=float(getattr(args, "sim_can_loss", 0) or 0), host=host)

    @property
    def url(self) -> list[str]:
        return ["--lcm-url", self.lcm_url] if self.lcm_url else []


@dataclass(frozen=True)
class Check:
    """How the pre-start checks load a process's configuration before anything
    starts: in-process with its own loader (`load(rig name)`), or its argv plus
    `flag` (it exits non-zero naming the problem). `needs_model`: only once the
    KSOM model it will use is known (after training)."""
    load: Callable[[str], Any] | None = None
    flag: str | None = None
    needs_model: bool = False


@dataclass(frozen=True)
class Replay:
    """Process replay (`rig replay --process NAME`): the channels the process
    reads (for this rig) and publishes (transport.yaml keys; the first is the
    one whose messages say which inputs they answer), the wall-clock fields of
    each output, and `answered(msg, inputs, rig)`: the (input channel, seq)
    pairs a message of the first output answers."""
    inputs: Callable[[Any], list[str]]
    outputs: tuple[str, ...]
    answered: Callable[[Any, list[str], Any], list[tuple[str, int]]]
    ignore: dict[str, frozenset[str]] = field(default_factory=dict)


@dataclass(frozen=True)
class Process:
    name: str                               # also its name on PROCESS_STATUS; "{host}" for a per-host process
    argv: Callable[[Settings], list[str]]
    stop_rank: int                          # a normal stop: lowest first
    failure_stop_rank: int                  # after a failure: lowest first (the bridge, so the arm halts)
    realtime: str | None = None             # its name in config/realtime.yaml fifo_priority (unlisted: SCHED_OTHER)
    host: str = LAUNCHER_HOST               # rig run-distributed: a name in HOSTS, or EVERY_REMOTE_HOST
    kinds: tuple[str, ...] | None = None    # the rig kinds (robot.kind) it runs for; None: every rig
    after_start_guard: bool = False         # start only after the bridge's first ARM_STATUS + start_guard_s
    failure_stop_delay_s: float = 0.0       # after a failure, stopped this long after those ranked before it
    check: Check | None = None
    replay: Replay | None = None

    def runs_for(self, kind: str) -> bool:
        return self.kinds is None or kind in self.kinds

    def instance(self, host: str | None = None) -> str:
        return self.name.format(host=host) if host is not None else self.name


def host_log(host: str) -> str:
    """The log the logger of a remote host writes into the run folder."""
    return f"rig-{host}.lcmlog.zst"


def _sim_settings(rig_name: str):
    from sim_arm.simulator import SimSettings
    return SimSettings.from_config(process_config("sim", rig_name), str(config_dir() / "sim.yaml"))


def _bridge_settings(rig_name: str):
    from arm_bridge.safety import Settings as BridgeSettings
    return BridgeSettings.from_config(process_config("bridge", rig_name), str(config_dir() / "bridge.yaml"))


def _controller_argv(s: Settings) -> list[str]:
    argv = [str(BUILD / "controller_cpp" / "controller"), "--rig", s.rig, "--law", s.law, *s.url]
    if s.model is not None:
        argv += ["--model", str(s.model)]
    if s.feed_forward is not None:
        argv.append("--feed-forward" if s.feed_forward else "--no-feed-forward")
    if s.ksom_paper:
        argv.append("--ksom-paper")
    if s.learn:
        argv += ["--learn", str(Path(s.learn).resolve())]
    return argv


def _features_answer(msg, inputs, _rig) -> list[tuple[str, int]]:
    """A VISION_FEATURES answers the camera frames it was made from (source_seq, -1: none)."""
    return [(ch, s) for ch, s in zip(inputs, msg.source_seq) if s >= 0]


# The input each ARM_COMMAND answers, by rig kind: what the controller steps on.
CONTROLLER_STEPS_ON = {"powercube7": "features", "vertical2": "status"}


def _command_answer(msg, _inputs, rig_cfg) -> list[tuple[str, int]]:
    if isinstance(msg, msgs.joint_command_t):
        return [(channel(CONTROLLER_STEPS_ON[rig_cfg.kind]), msg.features_seq)]
    return []


PROCESSES: tuple[Process, ...] = (
    Process("logger", lambda s: [str(VENV_BIN / "rig"), "log", "-o", str(s.run_dir / "rig.lcmlog.zst"), *s.url],
            stop_rank=4, failure_stop_rank=4, realtime="logger"),
    # One more logger on each remote host: what that host received, and when (per-link latency).
    Process("logger-{host}", lambda s: [str(VENV_BIN / "rig"), "log", "--name", f"logger-{s.host}", "-o",
                                        str(s.run_dir / host_log(s.host)), *s.url],
            stop_rank=5, failure_stop_rank=5, realtime="logger", host=EVERY_REMOTE_HOST),
    Process("sim_arm", lambda s: [str(VENV_BIN / "sim_arm"), "--rig", s.rig, *s.url,
                                  *(["--can-loss", str(s.sim_can_loss)] if s.sim_can_loss else [])],
            # The simulator stands in for the hardware, which does not stop with the
            # software: after a failure it runs past the module watchdog, so the log
            # shows how the arm came to rest.
            stop_rank=3, failure_stop_rank=3, failure_stop_delay_s=0.5, realtime="sim_arm", host="robot",
            check=Check(load=_sim_settings)),
    Process("arm_bridge", lambda s: [str(VENV_BIN / "arm_bridge"), "--rig", s.rig,
                                     "--can-log", str(s.run_dir / "can.log"), *s.url],
            stop_rank=2, failure_stop_rank=0, realtime="arm_bridge", host="robot",
            check=Check(load=_bridge_settings)),
    Process("vision_proc", lambda s: [str(BUILD / "vision_proc" / "vision_proc"), "--rig", s.rig, *s.url],
            stop_rank=1, failure_stop_rank=2, realtime="vision_proc", host="vision",
            check=Check(flag="--check"),
            replay=Replay(inputs=lambda rig_cfg: [c.channel for c in rig_cfg.cameras], outputs=("features",),
                          answered=_features_answer,
                          ignore={"features": frozenset({"utime", "processing_ns"})})),
    # The bridge rejects a controller whose first command follows its first
    # ARM_STATUS within the start guard (Drake's guard against a controller
    # left running): it starts only after that window.
    Process("controller", _controller_argv, stop_rank=0, failure_stop_rank=1, realtime="controller",
            after_start_guard=True, check=Check(flag="--check", needs_model=True),
            replay=Replay(inputs=lambda _rig: [channel(k) for k in ("features", "status", "target")],
                          outputs=("command", "controller_status"), answered=_command_answer,
                          ignore={"controller_status": frozenset({"utime", "step_ns"})})),
)


def _valid(table) -> None:
    names = [p.name for p in table]
    if len(set(names)) != len(names):
        raise ValueError(f"process table: names repeat: {names}")
    for p in table:
        if p.host not in (*HOSTS, EVERY_REMOTE_HOST):
            raise ValueError(f"process table: {p.name}: host {p.host!r} is not one of {HOSTS}")
        if ("{host}" in p.name) != (p.host == EVERY_REMOTE_HOST):
            raise ValueError(f"process table: {p.name}: a per-host process, and only one, has '{{host}}' in its name")


_valid(PROCESSES)


def entry(name: str) -> Process | None:
    """The table entry of a process name (`logger-robot` is an instance of `logger-{host}`)."""
    for p in PROCESSES:
        if p.name == name:
            return p
        if p.host == EVERY_REMOTE_HOST:
            prefix, _, suffix = p.name.partition("{host}")
            if name.startswith(prefix) and name.endswith(suffix) and len(name) > len(prefix) + len(suffix):
                return p
    return None


def host_of(name: str) -> str:
    """The host a process runs on in `rig run-distributed` (an unknown name: the launcher's)."""
    p = entry(name)
    if p is None:
        return LAUNCHER_HOST
    if p.host == EVERY_REMOTE_HOST:
        prefix, _, suffix = p.name.partition("{host}")
        return name[len(prefix):len(name) - len(suffix)]
    return p.host


def for_rig(rig_name: str) -> list[Process]:
    """The processes a rig runs (per-host ones included), in start order."""
    kind = load_rig(rig_name).kind
    return [p for p in PROCESSES if p.runs_for(kind)]


def names_for(rig_name: str, remote_hosts=()) -> list[str]:
    """The process names `rig run` starts, in start order; the per-host ones
    only for the remote hosts given (a distributed run)."""
    out = []
    for p in for_rig(rig_name):
        if p.host != EVERY_REMOTE_HOST:
            out.append(p.name)
        else:
            # the order the launcher has always started them in: the last host's first
            out += [p.instance(h) for h in reversed(list(remote_hosts))]
    return out


def replayable() -> list[str]:
    return [p.name for p in PROCESSES if p.replay is not None]


_REALTIME: tuple[bool, str] | None = None


def realtime_available() -> tuple[bool, str]:
    """Once per launcher: may the rig's processes run SCHED_FIFO here?"""
    global _REALTIME
    if _REALTIME is None:
        _REALTIME = realtime.available()
    return _REALTIME


def command(p: Process, settings: Settings, hosts: dict[str, str] | None = None) -> list[str]:
    """The argv the launcher runs: `chrt` at the process's priority (where
    allowed), inside its host's namespace when that host is given (HOST -> pid
    of its namespace holder)."""
    argv = realtime.command(p.realtime, p.argv(settings), realtime_available()[0]) if p.realtime else p.argv(settings)
    host = settings.host if p.host == EVERY_REMOTE_HOST else p.host
    if hosts and host in hosts:
        argv = ["nsenter", f"--net=/proc/{hosts[host]}/ns/net", "--", *argv]
    return argv


def hosts_of(args) -> dict[str, str]:
    """HOST -> pid of its namespace holder, from `--host HOST=PID` (set by `rig run-distributed`)."""
    return dict(h.split("=", 1) for h in getattr(args, "hosts", []))


def process_specs(args, run_dir: Path, model: Path | None) -> dict[str, ManagedProcess]:
    """Every process of the run, in start order, ready to start (the launcher's
    and the tests' way of starting the rig). `args` as `rig run` parses them;
    `args.hosts` (HOST=PID, set by `rig run-distributed`) puts each process in
    its host and adds the per-host ones."""
    hosts = hosts_of(args)
    specs = {}
    for name in names_for(args.rig, [h for h in hosts if h != LAUNCHER_HOST]):
        p = entry(name)
        settings = Settings.of(args, run_dir, model, host=host_of(name) if p.host == EVERY_REMOTE_HOST else None)
        specs[name] = ManagedProcess(name, command(p, settings, hosts), Path(run_dir) / f"{name}.log")
    return specs


def stop_order(names, failure: bool = False) -> list[str]:
    """`names` (in start order) in the order they are stopped: by rank, ties in start order."""
    rank = (lambda n: entry(n).failure_stop_rank) if failure else (lambda n: entry(n).stop_rank)
    return sorted(names, key=rank)
