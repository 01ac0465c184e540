"""rig run / rig up: start the processes of the process table (process_table.py)
in its order inside the private network namespace, wait for each one's
PROCESS_STATUS, run the scenario (run) or wait for Ctrl-C (up), then stop
everything by the table's stop ranks. If a process dies, stop the rest (the
bridge first, so the arm halts), say which one and show its last output
lines, and exit non-zero."""
from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
import time
from datetime import datetime
from pathlib import Path

import lcm

import rig
from rigcommon import realtime
from rigcommon.machine_stall import HELD, Stall, StallWatchThread
from rigcommon.config import REPO_ROOT, ConfigError, channel, config_dir, lcm_url, load_rig, process_config
from rigcommon.netns import isolation_problem

from . import prestart, process_table
from .machine_lock import MachineLock
from ..messages import ChannelStats, bridge_fault, read_log
from ..models import analyze, ensure_model
from .process_table import VENV_BIN, realtime_available
from .procs import ManagedProcess, describe_exit
from ..scoring.results import fmt, print_results
from ..scoring.scenario import Scenario, progress_printer, wait_for_message
from ..scoring.tasks import TASKS, load_task_file, make_task
from ..scoring.timing import windows_for

READY_TIMEOUT_S = 60.0


class StopRequested(Exception):
    """SIGINT or SIGTERM reached the launcher."""


class BridgeFaulted(RuntimeError):
    """arm_bridge reported FAULT (modules halted): the run cannot go on."""


class ProcessDied(RuntimeError):
    def __init__(self, proc: ManagedProcess, code: int):
        super().__init__(f"{proc.name} ({describe_exit(code)})")
        self.proc, self.code = proc, code


def add_arguments(parser, scenario: bool = True) -> None:
    parser.add_argument("--rig", default="powercube7", choices=list(TASKS))
    parser.add_argument("--law", help="ksom, ibvs-global, ibvs-local (powercube7); pd-rbf, pd (vertical2)")
    parser.add_argument("--model", help="KSOM model file (default: trained on demand, cached by config hash)")
    ff = parser.add_mutually_exclusive_group()
    ff.add_argument("--feed-forward", action="store_true", default=None,
                    help="7-DOF: feed the target's image velocity forward (θ̇ = ΣhA(u̇_t + Kp e)); default from "
                         "config/controller.yaml")
    ff.add_argument("--no-feed-forward", dest="feed_forward", action="store_false",
                    help="7-DOF: do not (the paper's P law)")
    parser.add_argument("--ksom-paper", action="store_true",
                        help="ksom: the paper-literal law (winner's ΣhA, P law at kp, no feed-forward "
                             "unless --feed-forward), whatever ksom.servo says; without --model, with the "
                             "paper's map (trained without ksom.training.polish)")
    parser.add_argument("--learn", metavar="FILE",
                        help="ksom: refine the map on-line while servoing and write the refined model to FILE "
                             "(a new file; `--model FILE` servos with it later)")
    parser.add_argument("--runs-dir", default=str(REPO_ROOT / "runs"), help="where run folders go")
    parser.add_argument("--lcm-url", help="LCM URL for every process")
    parser.add_argument("--sim-can-loss", type=float, default=0.0, metavar="FRACTION",
                        help="fault injection: the simulated modules lose this fraction of the bridge's CAN frames")
    if scenario:
        parser.add_argument("--task", default="all",
                            help="positioning|line|ellipse (powercube7), square-x|square-y (vertical2), or all")
        parser.add_argument("--start", nargs=3, type=float, metavar=("X", "Y", "Z"), help="positioning start, m")
        parser.add_argument("--goal", nargs=3, type=float, metavar=("X", "Y", "Z"), help="positioning goal, m")
        parser.add_argument("--from", dest="line_from", nargs=3, type=float, metavar=("X", "Y", "Z"),
                            help="line start, m")
        parser.add_argument("--to", dest="line_to", nargs=3, type=float, metavar=("X", "Y", "Z"), help="line end, m")
        parser.add_argument("--duration", type=float, help="scored duration of each task, s")
        parser.add_argument("--tasks", metavar="FILE", dest="task_file",
                            help="run the lines and positioning tasks listed in this YAML/JSON file instead "
                                 "(README: task files)")
        parser.add_argument("--json", help="also write the results to this file")
        parser.add_argument("--no-report", action="store_true", help="skip the figures and report.md")
    # Set by `rig run-distributed`: run processes inside other hosts' namespaces (HOST=PID of its holder).
    parser.add_argument("--host", dest="hosts", action="append", default=[], help=argparse.SUPPRESS)


def reexec_isolated() -> None:
    """`rig run` works from any shell: re-enter through tools/isolate when needed."""
    if isolation_problem():
        os.execv(str(REPO_ROOT / "tools" / "isolate"),
                 [str(REPO_ROOT / "tools" / "isolate"), str(VENV_BIN / "rig"), *sys.argv[1:]])


def new_run_dir(runs_dir: Path) -> Path:
    run_dir = runs_dir / datetime.now().strftime("%Y%m%d-%H%M%S")
    while run_dir.exists():
        run_dir = run_dir.with_name(run_dir.name + "x")
    run_dir.mkdir(parents=True)
    latest = runs_dir / "latest"
    if latest.is_symlink() or latest.exists():
        latest.unlink()
    latest.symlink_to(run_dir.name)
    (run_dir / "rig.pid").write_text(f"{os.getpid()}\n")   # `make spy` enters this process's namespace
    return run_dir


def record_realtime(run_dir: Path, procs: dict[str, ManagedProcess]) -> dict:
    """realtime.json: the policy and priority each thread of each process (and of
    its children, the render worker) actually runs at."""
    ok, why = realtime_available()
    record = {"fifo_available": ok, "reason": why, "settings": realtime.settings(), "processes": {}}
    for name, proc in procs.items():
        if proc.pid is None:
            continue
        record["processes"][name] = {str(pid): realtime.snapshot(pid) for pid in [proc.pid, *descendants(proc.pid)]}
    (run_dir / "realtime.json").write_text(json.dumps(record, indent=1))
    return record


def descendants(pid: int) -> list[int]:
    children: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            ppid = int(stat.read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        children.setdefault(ppid, []).append(int(stat.parent.name))
    out, todo = [], list(children.get(pid, []))
    while todo:
        p = todo.pop()
        out.append(p)
        todo += children.get(p, [])
    return sorted(out)


class Rig:
    """The running processes and the launcher's own LCM instance."""

    def __init__(self, procs: dict[str, ManagedProcess], url: str, start_guard_s: float):
        self.procs = procs
        self.lc = lcm.LCM(url)
        # Signals (a stop, a child's death) wake the LCM waits through this pipe,
        # whichever thread the kernel gives them to.
        self.wake_r, self.wake_w = os.pipe()
        os.set_blocking(self.wake_w, False)
        self.running: set[int] = set()     # pids that reported RUNNING
        self.first_arm_status: float | None = None
        self.start_guard_s = start_guard_s
        self.stop_signal: int | None = None
        self.bridge_fault: str | None = None
        self.fail_on_fault = True
        self._seen_fault = ""
        self.lc.subscribe(channel("process_status"), self._on_status)
        self._status_sub = self.lc.subscribe(channel("status"), self._on_arm_status)

    def _on_arm_status(self, _ch, _data):
        self.first_arm_status = self.first_arm_status or time.monotonic()

    def _on_status(self, _ch, data):
        try:
            msg = rig.process_status_t.decode(data)
        except Exception:
            return
        if msg.state == rig.process_status_t.RUNNING:
            self.running.add(msg.pid)
        _, fault = bridge_fault(msg)
        if fault is not None and fault != self._seen_fault:
            self.bridge_fault = self._seen_fault = fault

    def on_signal(self, signum, _frame) -> None:
        self.stop_signal = signum

    def pump(self, ms: int) -> None:
        wait_for_message(self.lc, ms / 1000, self.wake_r)
        self.check()

    def check(self) -> None:
        """Raises StopRequested after a signal, ProcessDied when any started process has exited."""
        if self.stop_signal is not None:
            raise StopRequested()
        if self.bridge_fault is not None and self.fail_on_fault:
            raise BridgeFaulted(self.bridge_fault)
        for proc in self.procs.values():
            code = proc.exit_code()
            if code is not None:
                raise ProcessDied(proc, code)

    def wait(self, until, what: str) -> None:
        deadline = time.monotonic() + READY_TIMEOUT_S
        while not until():
            self.pump(50)
            if time.monotonic() > deadline:
                raise TimeoutError(f"{what} within {READY_TIMEOUT_S:.0f} s")

    def start(self, say) -> None:
        """In start order (process_table), each waited for until it says RUNNING on PROCESS_STATUS."""
        for name, proc in self.procs.items():
            if process_table.entry(name).after_start_guard:
                self.wait(lambda: self.first_arm_status is not None, "arm_bridge published no ARM_STATUS")
                self.wait(lambda: time.monotonic() - self.first_arm_status > self.start_guard_s + 0.2,
                          "start guard")
                self.lc.unsubscribe(self._status_sub)
            say(f"starting {name}: {' '.join(proc.argv)}")
            proc.start()
            self.wait(lambda: proc.pid in self.running,
                      f"{name} did not report RUNNING on PROCESS_STATUS (see {proc.log_path})")

    def stop(self, failure: bool = False) -> None:
        """By stop rank (process_table); after a failure the bridge first, so the arm halts."""
        for name in process_table.stop_order(self.procs, failure):
            if failure:
                time.sleep(process_table.entry(name).failure_stop_delay_s)
            self.procs[name].stop()


class MachineStallPublisher:
    """MACHINE_STALL for each time the machine itself stopped a vCPU
    (rigcommon.machine_stall: the host took it, or the kernel held its
    real-time threads), from a thread with its own LCM instance: the log then
    holds it, and the scored windows around it are marked invalid."""

    def __init__(self, url: str, probes: bool):
        self.lc, self.seq = lcm.LCM(url), 0
        self._lock = threading.Lock()      # called from the watch thread and the probes' readers
        self.thread = StallWatchThread(on_stall=self.publish, probes=probes)

    def publish(self, stall: Stall) -> None:
        m = rig.machine_stall_t()
        m.cpu, m.utime = stall.cpu, int(stall.end * 1e6)
        m.kind = m.HELD if stall.kind == HELD else m.STOLEN
        m.seconds, m.interval_s = stall.seconds, stall.end - stall.start
        with self._lock:
            m.seq, self.seq = self.seq, self.seq + 1
            self.lc.publish(channel("machine_stall"), m.encode())

    def start(self) -> None:
        self.thread.start()

    def stop(self) -> None:
        self.thread.stop()

    def explain(self) -> str:
        """For a failed run: what the machine did, if anything."""
        stalls = self.thread.watch.between(0, time.time())
        if not stalls:
            return ""
        return ("rig: during this run " + "; ".join(s.describe() for s in stalls)
                + " — no priority inside the guest helps against these (README, \"The machine's own stalls\")")


def flush_pending_writes() -> None:
    """Write back the page cache before anything real-time starts. On this VM
    class a writeback of a build's or a pip install's dirty pages stalls
    loopback UDP between FIFO threads by 16 ms at p99 and up to 100 ms
    (bench/probe_loopback_latency.py) — the bridge's and the emulated modules'
    path. Left to the kernel, it lands in the first minute of the run."""
    t0 = time.monotonic()
    os.sync()
    if (took := time.monotonic() - t0) > 1.0:
        say(f"wrote back the disk's pending writes first ({took:.1f} s)")


def say(text: str) -> None:
    print(f"rig: {text}", flush=True)


def run(args) -> int:
    reexec_isolated()
    return launch(args, with_scenario=True)


def default_law(rig_name: str) -> str:
    """The rig's law in config/controller.yaml (what the controller runs without --law)."""
    cfg = process_config("controller", rig_name)
    if "law" not in cfg:
        raise ConfigError(f"{config_dir() / 'controller.yaml'}: {rig_name}: missing key 'law'")
    return str(cfg["law"])


def launch(args, with_scenario: bool) -> int:
    args.law = args.law or default_law(args.rig)
    rig_cfg = load_rig(args.rig)
    prestart.check_configs(args)       # a bad configuration stops here: nothing started, no run folder
    if with_scenario:
        args.scenario_tasks = scenario_tasks(args, rig_cfg)    # and so does a bad task
    lock = MachineLock()
    lock.acquire()                     # a second rig on the machine stops here too
    try:
        return _launch_locked(args, with_scenario, rig_cfg, lock)
    finally:
        lock.release()


def model_for_run(args, say=print) -> Path | None:
    """--model, else for ksom the cached model of the config (trained if missing): the
    paper's training alone for the paper-literal law (--ksom-paper)."""
    if args.model:
        return Path(args.model)
    if args.law != "ksom":
        return None
    return ensure_model(args.rig, say, paper=bool(getattr(args, "ksom_paper", False)))


def _launch_locked(args, with_scenario: bool, rig_cfg, lock: MachineLock) -> int:
    try:
        model = model_for_run(args, say)
    except RuntimeError as exc:         # ksom_train refused the configuration (its reason is above)
        raise ConfigError(str(exc)) from None
    args.law_detail = prestart.check_controller(args, model)
    run_dir = new_run_dir(Path(args.runs_dir))
    lock.note_run_dir(run_dir)
    say(f"run folder {run_dir}")
    procs = process_table.process_specs(args, run_dir, model)
    flush_pending_writes()
    fifo, why = realtime_available()
    if fifo:
        realtime.raise_self("rig")     # the scenario: TARGET on time, no feature missed
    else:
        say(f"real-time priority not available ({why}): every process runs SCHED_OTHER, "
            "so a busy machine will show in this run's timing")
    (run_dir / "rig.json").write_text(json.dumps(
        {"command": sys.argv, "rig": args.rig, "law": args.law, "realtime": {"fifo": fifo, "reason": why},
         "processes": {name: p.argv for name, p in procs.items()}}, indent=1))
    bus = Rig(procs, lcm_url(args.lcm_url), float(process_config("bridge", args.rig)["start_guard_s"]))
    signal.signal(signal.SIGINT, bus.on_signal)
    signal.signal(signal.SIGTERM, bus.on_signal)
    # A child's death wakes the LCM wait at once, and the check after it names it: polled
    # alone (every 20 ms in the scenario), it was seen 19-36 ms after a kill -9 of the logger,
    # and the arm at rest (SIM_TRUTH, 30 Hz) up to 106 ms after it against the test's 100 ms.
    signal.signal(signal.SIGCHLD, lambda *_: None)
    previous_wake_fd = signal.set_wakeup_fd(bus.wake_w)
    results, status, failure = [], 0, False
    stalls = MachineStallPublisher(lcm_url(args.lcm_url), probes=fifo)   # a probe below FIFO 99 proves nothing
    stalls.start()
    try:
        bus.start(say)
        record_realtime(run_dir, procs)
        say("all processes running")
        if with_scenario:
            results = run_scenario(args, bus, rig_cfg)
            bus.pump(50)           # a FAULT at the very end of the last task still fails the run
        else:
            say("rig is up; `make spy` to watch it, Ctrl-C to stop")
            bus.fail_on_fault = False   # `rig up`: the user may RESET_FAULT and go on
            while True:
                bus.pump(100)
                if bus.bridge_fault:
                    say(f"arm_bridge: {bus.bridge_fault}")
                    bus.bridge_fault = None
    except ProcessDied as died:
        print(f"\nrig: {died.proc.name} died ({describe_exit(died.code)}); stopping the rest. "
              f"Last lines of {died.proc.log_path}:", file=sys.stderr)
        print("\n".join("    " + line for line in died.proc.tail().splitlines()), file=sys.stderr)
        status, failure = 1, True
    except BridgeFaulted as exc:
        print(f"\nrig: arm_bridge reported a fault, the arm is halted: {exc}\n"
              f"rig: stopping; see {procs['arm_bridge'].log_path}", file=sys.stderr)
        status, failure = 1, True
    except TimeoutError as exc:
        print(f"\nrig: {exc}; stopping", file=sys.stderr)
        status, failure = 1, True
    except StopRequested:
        status = 130
        print("\nrig: interrupted; stopping", file=sys.stderr)
    except BaseException:
        failure = True
        raise
    finally:
        # Whatever happened (a bug in the scenario included), nothing is left running.
        bus.stop(failure)
        stalls.stop()
        signal.set_wakeup_fd(previous_wake_fd)
        signal.signal(signal.SIGCHLD, signal.SIG_DFL)
        realtime.lower_self()
        if failure and (why := stalls.explain()):
            print(why, file=sys.stderr)
        say(f"stopped; logs in {run_dir}")
    if status:
        return status
    if results:
        if model is not None:
            analyze(model, args.rig, run_dir)
        write_results(args, run_dir, results, rig_cfg)
    return status


def scenario_tasks(args, rig_cfg) -> list:
    """The tasks `rig run` will score: --tasks FILE, or --task (all: the rig's own) with the
    command line's points."""
    if args.task_file:
        if args.task != "all" or any(v is not None for v in (args.start, args.goal, args.line_from, args.line_to)):
            raise ConfigError("--tasks FILE lists the tasks and their points: not with --task, --start, "
                              "--goal, --from or --to")
        return load_task_file(args.rig, args.task_file, rig_cfg.tasks, args.duration)
    overrides = {"start": args.start, "goal": args.goal, "from": args.line_from, "to": args.line_to,
                 "duration": args.duration}
    names = TASKS[args.rig] if args.task == "all" else [args.task]
    try:
        return [make_task(args.rig, name, rig_cfg.tasks, overrides) for name in names]
    except KeyError as exc:
        raise ConfigError(exc.args[0]) from None


def run_scenario(args, bus: Rig, rig_cfg) -> list[dict]:
    tasks = args.scenario_tasks
    scenario = Scenario(bus.lc, args.rig, args.law, progress=progress_printer(), wake_fd=bus.wake_r)
    results = []
    for task in tasks:
        results.append(scenario.run_task(task, check=bus.check))
        results[-1]["law_detail"] = getattr(args, "law_detail", "")   # what the controller said it runs
        print()
        r = results[-1]
        say(f"{task.name}: final {fmt(r['final_error_px'], '{:.3f}')} px, rms {fmt(r['rms_error_px'], '{:.3f}')} px")
    return results


def judge_from_log(log: Path, results: list[dict], rig_cfg) -> None:
    """Per task, from the logger's record of its window: messages_lost (sequence
    gaps) and timing (camera rates, simulator lag, STALE statuses, value ages;
    a window the rig did not run in real time is marked invalid)."""
    windows = [(r, ChannelStats(), timing) for r, timing in zip(results, windows_for(results, rig_cfg))]
    for event in read_log(log):
        for _, stats, timing in windows:
            if timing.contains(event.timestamp):
                stats.add(event.channel, event.data)
                timing.add(event.channel, event.data)
    for r, stats, timing in windows:
        r["messages_lost"] = stats.lost()
        r["timing"] = timing.summary()


def write_results(args, run_dir: Path, results: list[dict], rig_cfg) -> None:
    log = run_dir / "rig.lcmlog.zst"
    if log.exists():
        judge_from_log(log, results, rig_cfg)
    (run_dir / "results.json").write_text(json.dumps(results, indent=1))
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1))
    print()
    print_results(results, rig_cfg)
    if not args.no_report:
        from ..scoring.report import write_report
        report = write_report(run_dir)
        say(f"report: {report}")


def up(args) -> int:
    reexec_isolated()
    return launch(args, with_scenario=False)
