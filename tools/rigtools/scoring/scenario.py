"""rig scenario: drives TARGET through the paper's tasks on a running rig,
decides when a task has settled and records its scored window (pixels from
the tracker, millimetres and joint limits from SIM_TRUTH) for the figures of
`scores`. The launcher runs it in-process."""
from __future__ import annotations

import json
import os
import select
import sys
import time
from collections import deque

import lcm
import numpy as np

import rig
from rigcommon.config import channel, lcm_url, load_rig
from rigcommon.netns import require_isolated

from ..messages import SequenceCounter, bridge_fault
from . import scores
from .tasks import TASKS, Positioning, Sample, SquareWave, TaskRecord, TruthSample, make_task

PUBLISH_PERIOD_S = 0.02
APPROACH_HOLD_S = 0.3
POSITIONING_DWELL_S = 2.0
# Only what the figures need: a Python subscriber to the 1 kHz status and
# command streams of vertical2 falls behind and loses features too.
WATCHED = ("features", "truth")
# How often the launcher's check (a dead process, a signal, a bridge FAULT) runs
# while a task is scored: a dead process is noticed within this and the arm must
# be still within 100 ms of the death (tests/faults/test_crashes.py). 50 ms left
# 107 ms to rest after a kill -9 of the logger (SIM_TRUTH comes at 30 Hz).
CHECK_PERIOD_S = 0.02
# After a window's end, wait at most this long for the features of images
# taken before it (they arrive one tracker latency later, ≈ 10–25 ms).
DRAIN_TIMEOUT_S = 0.25
REFERENCE_HISTORY = 200    # published set points kept (4 s at PUBLISH_PERIOD_S)


def wait_for_message(lc: lcm.LCM, timeout_s: float, wake_fd: int | None = None) -> bool:
    """Handle one LCM message if one comes within `timeout_s`; return early, True, when
    `wake_fd` (signal.set_wakeup_fd's pipe) becomes readable: a signal arrived, whichever
    thread the kernel gave it to (a child's death among them: the launcher names it at once)."""
    if wake_fd is None:
        try:
            lc.handle_timeout(max(1, int(timeout_s * 1000)))
            return False
        except OSError:            # interrupted by a signal
            return True
    ready = select.select([lc.fileno(), wake_fd], [], [], timeout_s)[0]
    if wake_fd in ready:
        os.read(wake_fd, 4096)
    if lc.fileno() in ready:
        lc.handle()
    return wake_fd in ready


class Scenario:
    def __init__(self, lc: lcm.LCM, rig_name: str, law: str, progress=None, wake_fd: int | None = None):
        self.lc, self.rig = lc, load_rig(rig_name)
        self.wake_fd = wake_fd
        self.law = law
        self.progress = progress or (lambda *a: None)
        self.features = None       # latest valid (ee, target) features
        self.truth = None
        self.record: TaskRecord | None = None
        self.phase_t0 = 0.0
        self.references = deque(maxlen=REFERENCE_HISTORY)  # vertical2: (utime, image set point) as published
        self.seq = {}
        self.newest = {}           # channel -> newest image / frame utime received
        self.target_seq = 0
        self._checked = 0.0
        self.origin = np.asarray(self.rig.image_frame.get("origin_px", [0, 0]), float)
        for key in WATCHED:
            sub = lc.subscribe(channel(key), self._on_message)
            sub.set_queue_capacity(1000)

    # -- inputs -------------------------------------------------------------
    def _on_message(self, ch, data):
        decoders = {channel("features"): rig.vision_features_t, channel("truth"): rig.sim_truth_t}
        try:
            msg = decoders[ch].decode(data)
        except Exception:
            return
        self.seq.setdefault(ch, SequenceCounter()).add(msg.seq)
        if ch == channel("features"):
            self.newest[ch] = max(self.newest.get(ch, 0), image_utime(msg))
            self._on_features(msg)
        elif ch == channel("truth"):
            self.newest[ch] = max(self.newest.get(ch, 0), msg.utime)
            self.truth = msg
            if self.record is not None:
                self.record.truth.append(TruthSample(msg.utime, self._error_mm(), np.array(msg.position),
                                                     np.array(msg.velocity)))

    def error_of(self, msg) -> np.ndarray | None:
        if not all(msg.ee_valid):
            return None
        ee = np.array(msg.ee)
        if self.rig.name == "vertical2":
            reference = self.reference_at(image_utime(msg))
            if reference is None:
                return None
            return reference - (ee - self.origin)
        if not all(msg.target_valid):
            return None
        return np.array(msg.target) - ee

    def unseen(self, msg) -> list[str]:
        """Which LED each camera did not find in `msg`, e.g. ["left camera: no target"]."""
        names = [c.name for c in self.rig.cameras]
        out = [f"{names[i]} camera: no end effector" for i, ok in enumerate(msg.ee_valid) if not ok]
        if self.rig.name != "vertical2":
            out += [f"{names[i]} camera: no target" for i, ok in enumerate(msg.target_valid) if not ok]
        return out

    def _on_features(self, msg):
        err = self.error_of(msg)
        self.features = (msg, err)
        if self.record is None or err is None:
            return
        utime = image_utime(msg)
        self.record.samples.append(Sample(utime, err))
        ee = np.array(msg.ee)
        self.record.features.append((utime, ee - self.origin if self.rig.name == "vertical2" else ee))

    def _error_mm(self) -> float | None:
        reference = self.reference_at(self.truth.utime) if self.truth is not None else None
        if self.truth is None or (self.rig.name == "vertical2" and reference is None):
            return None
        tip = np.array(self.truth.tip)
        if self.rig.name == "vertical2":
            goal = self.rig.cameras[0].point_on_plane(reference + self.origin)
        else:
            goal = np.array(self.truth.target)
        return 1000.0 * float(np.linalg.norm(tip - goal))

    # -- outputs ------------------------------------------------------------
    def publish_target(self, task, phase, t, value, velocity):
        msg = rig.target_t()
        msg.utime = int(time.time() * 1e6)
        msg.seq = self.target_seq
        self.target_seq += 1
        msg.task, msg.phase, msg.task_time, msg.kind = task.name, phase, t, task.kind
        msg.n = len(value)
        msg.value, msg.velocity = [float(v) for v in value], [float(v) for v in velocity]
        if task.kind == rig.target_t.IMAGE:
            self.set_reference(msg.utime, value)
        self.lc.publish(channel("target"), msg.encode())

    def set_reference(self, utime: int, value) -> None:
        self.references.append((utime, np.asarray(value, float)))

    def reference_at(self, utime: int) -> np.ndarray | None:
        """The image set point in force at utime (the last one published by
        then): a sample is scored against the reference of its own instant,
        not the one in force when it arrived."""
        for published, value in reversed(self.references):    # the newest, as a rule
            if published <= utime:
                return value
        return self.references[0][1] if self.references else None

    # -- the run --------------------------------------------------------------
    def pump(self, until: float, check) -> None:
        while (left := until - time.monotonic()) > 0:
            if wait_for_message(self.lc, min(left, 0.01), self.wake_fd):   # a signal: `check` says why
                self._checked = time.monotonic()
                check()
            if time.monotonic() - self._checked > CHECK_PERIOD_S:
                self._checked = time.monotonic()
                check()

    def drain(self, end_us: int, check) -> None:
        """Keep receiving (publishing nothing) until features and truth of an
        instant after end_us have arrived — so every one imaged inside the
        window is in the record — or DRAIN_TIMEOUT_S has passed (LEDs lost,
        no SIM_TRUTH on a real arm)."""
        deadline = time.monotonic() + DRAIN_TIMEOUT_S
        streams = [channel("features")] + ([channel("truth")] if self.record.truth else [])
        while time.monotonic() < deadline and any(self.newest.get(ch, 0) <= end_us for ch in streams):
            self.pump(min(deadline, time.monotonic() + 0.005), check)

    def current_error(self) -> float | None:
        if self.features is None or self.features[1] is None:
            return None
        return scores.error_norm_px(self.features[1])

    def run_task(self, task, check=lambda: None) -> dict:
        # Approach: hold the start point until the arm is there (unscored).
        t0 = time.monotonic()
        inside_since = None
        reached = True
        unseen: list[str] = []
        while True:
            t = time.monotonic() - t0
            self.publish_target(task, "approach", t, task.start, np.zeros(len(task.start)))
            self.pump(time.monotonic() + PUBLISH_PERIOD_S, check)
            err = self.current_error()
            self.progress(task.name, "approach", t, err)
            if err is not None and err < task.approach_error_px:
                inside_since = inside_since or time.monotonic()
                if time.monotonic() - inside_since > APPROACH_HOLD_S:
                    break
            else:
                inside_since = None
            if t > task.approach_timeout:
                unseen = self.unseen(self.features[0]) if err is None and self.features is not None else []
                print(f"\nrig scenario: {task.name}: the arm did not reach the start point within "
                      f"{task.approach_timeout:.0f} s (|e| = {err}"
                      + (f"; {', '.join(unseen)}" if unseen else "") + "); scoring from where it is",
                      file=sys.stderr)
                reached = False
                break
        approach = {"reached": reached, "seconds": t, "error_px": err}
        if unseen:
            approach["unseen"] = unseen
        # Scored phase.
        before = {ch: c.lost for ch, c in self.seq.items()}
        window_start = int(time.time() * 1e6)
        self.record = TaskRecord(task, start_us=window_start)
        self.phase_t0 = time.monotonic()
        while True:
            t = time.monotonic() - self.phase_t0
            value, velocity = task.target(t)
            self.publish_target(task, "scored", t, value, velocity)
            self.pump(time.monotonic() + PUBLISH_PERIOD_S, check)
            err = self.current_error()
            self.progress(task.name, "scored", t, err)
            if isinstance(task, Positioning):
                settled = self.record.settled_at()
                if settled is not None and t - settled >= task.settle_hold_s + POSITIONING_DWELL_S:
                    break
                if t > task.timeout:
                    break
            elif t >= task.duration:
                break
        # The window ends now; what was imaged before now is scored, however late it arrives.
        self.record.end_us = int(time.time() * 1e6)
        self.drain(self.record.end_us, check)
        record, self.record = self.record, None
        # Gaps as this process saw them; the launcher replaces them with the
        # logger's count (this process may itself miss messages under load).
        record.lost = {ch: c.lost - before.get(ch, 0) for ch, c in self.seq.items()}
        result = record.results(self.rig.name, self.law, self.rig.joints)
        result["window_utime"] = [record.start_us, record.end_us]
        result["approach"] = approach     # reached: False when the window started from wherever the arm was
        if isinstance(task, SquareWave):
            result["reference_px"] = task.center.tolist()
        if hasattr(task, "speed"):
            result["speed_m_s"] = task.speed
        return result


def image_utime(msg) -> int:
    """The instant a VISION_FEATURES message describes: its newest source image, µs."""
    return max(msg.source_utime) if len(msg.source_utime) else msg.utime


def add_arguments(parser) -> None:
    parser.add_argument("--rig", default="powercube7", choices=list(TASKS))
    parser.add_argument("--law", default="ksom", help="the law the running controller uses (for the table)")
    parser.add_argument("--task", default="all", help="task name or 'all'")
    parser.add_argument("--lcm-url")
    parser.add_argument("--json", help="write the results here")


class BridgeFault(RuntimeError):
    """arm_bridge says FAULT: the modules are halted, no task can be scored."""


class BridgeWatch:
    """`rig scenario`'s check on a rig it did not start: arm_bridge's PROCESS_STATUS
    message starts with "FAULT" while the bridge is faulted (the launcher's
    `rig run` has its own check)."""

    def __init__(self, lc: lcm.LCM):
        self.fault: str | None = None
        lc.subscribe(channel("process_status"), self._on_status)

    def _on_status(self, _ch, data):
        try:
            from_bridge, fault = bridge_fault(rig.process_status_t.decode(data))
        except Exception:
            return
        if from_bridge:
            self.fault = fault

    def check(self) -> None:
        if self.fault is not None:
            raise BridgeFault(self.fault)


def run(args) -> int:
    url = lcm_url(args.lcm_url)
    if url.startswith("udpm://"):
        require_isolated("rig scenario")
    from .results import print_results
    lc = lcm.LCM(url)
    watch = BridgeWatch(lc)
    scenario = Scenario(lc, args.rig, args.law, progress=progress_printer())
    names = TASKS[args.rig] if args.task == "all" else [args.task]
    results, status = [], 0
    try:
        for n in names:
            results.append(scenario.run_task(make_task(args.rig, n, scenario.rig.tasks), watch.check))
    except BridgeFault as fault:
        print(f"\nrig scenario: arm_bridge: {fault}\nrig scenario: stopped after {len(results)} of "
              f"{len(names)} task(s); those are reported", file=sys.stderr)
        status = 1
    print()
    print_results(results, scenario.rig)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)
    return status


def progress_printer(period: float = 1.0):
    """Live progress: a line as each phase begins, then one per second
    (rewritten in place on a terminal)."""
    last = [0.0, None]
    tty = sys.stdout.isatty()

    def show(task, phase, t, err):
        now = time.monotonic()
        if now - last[0] < period and last[1] == (task, phase):
            return
        last[:] = [now, (task, phase)]
        text = f"[{task}] {phase:8s} t = {t:6.1f} s  |e| = " + (f"{err:8.3f} px" if err is not None else "   (no features)")
        print(("\r" + text + "   ") if tty else text, end="" if tty else "\n", flush=True)
    return show
