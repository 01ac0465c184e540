"""rig scenario: drives TARGET through the paper's tasks on a running rig,
decides when a task has settled and measures it (pixels from the tracker,
millimetres and joint limits from SIM_TRUTH). The launcher runs it in-process."""
from __future__ import annotations

import json
import sys
import time

import lcm
import numpy as np

import rig
from rigcommon.config import channel, lcm_url, load_rig
from rigcommon.netns import require_isolated

from ..messages import SequenceCounter
from .tasks import TASKS, Positioning, Sample, SquareWave, TaskRecord, make_task

PUBLISH_PERIOD_S = 0.02
APPROACH_HOLD_S = 0.3
POSITIONING_DWELL_S = 2.0
# Only what the figures need: a Python subscriber to the 1 kHz status and
# command streams of vertical2 falls behind and loses features too.
WATCHED = ("features", "truth")
CHECK_PERIOD_S = 0.05




class Scenario:
    def __init__(self, lc: lcm.LCM, rig_name: str, law: str, progress=None):
        self.lc, self.rig = lc, load_rig(rig_name)
        self.law = law
        self.progress = progress or (lambda *a: None)
        self.features = None       # latest valid (ee, target) features
        self.truth = None
        self.record: TaskRecord | None = None
        self.phase_t0 = 0.0
        self.reference = None      # vertical2: the current image set point
        self.seq = {}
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
            self._on_features(msg)
        elif ch == channel("truth"):
            self.truth = msg
            if self.record is not None:
                self.record.positions.append(np.array(msg.position))
                self.record.velocities.append(np.array(msg.velocity))

    def error_of(self, msg) -> np.ndarray | None:
        if not all(msg.ee_valid):
            return None
        ee = np.array(msg.ee)
        if self.rig.name == "vertical2":
            if self.reference is None:
                return None
            return self.reference - (ee - self.origin)
        if not all(msg.target_valid):
            return None
        return np.array(msg.target) - ee

    def _on_features(self, msg):
        err = self.error_of(msg)
        self.features = (msg, err)
        if self.record is None or err is None:
            return
        t = time.monotonic() - self.phase_t0
        self.record.samples.append(Sample(t, err, self._error_mm()))
        ee = np.array(msg.ee)
        self.record.features.append((t, ee - self.origin if self.rig.name == "vertical2" else ee))

    def _error_mm(self) -> float | None:
        if self.truth is None:
            return None
        tip = np.array(self.truth.tip)
        if self.rig.name == "vertical2":
            goal = self.rig.cameras[0].point_on_plane(self.reference + self.origin)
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
            self.reference = np.asarray(value, float)
        self.lc.publish(channel("target"), msg.encode())

    # -- the run --------------------------------------------------------------
    def pump(self, until: float, check) -> None:
        while (left := until - time.monotonic()) > 0:
            try:
                self.lc.handle_timeout(max(1, int(min(left, 0.01) * 1000)))
            except OSError:        # interrupted by a signal: let `check` say why
                check()
                raise
            if time.monotonic() - self._checked > CHECK_PERIOD_S:
                self._checked = time.monotonic()
                check()

    def current_error(self) -> float | None:
        if self.features is None or self.features[1] is None:
            return None
        return float(np.linalg.norm(self.features[1]))

    def run_task(self, task, check=lambda: None) -> dict:
        # Approach: hold the start point until the arm is there (unscored).
        t0 = time.monotonic()
        inside_since = None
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
                print(f"\nrig scenario: {task.name}: the arm did not reach the start point within "
                      f"{task.approach_timeout:.0f} s (|e| = {err}); scoring from where it is", file=sys.stderr)
                break
        # Scored phase.
        before = {ch: c.lost for ch, c in self.seq.items()}
        window_start = int(time.time() * 1e6)
        self.record = TaskRecord(task)
        self.phase_t0 = time.monotonic()
        settled_at = None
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
                    settled_at = settled
                    break
                if t > task.timeout:
                    break
            elif t >= task.duration:
                break
        record, self.record = self.record, None
        record.lost = {ch: c.lost - before.get(ch, 0) for ch, c in self.seq.items()}
        result = record.results(self.rig.name, self.law, self.rig.joints)
        # Gaps as this process saw them; the launcher replaces them with the
        # logger's count (this process may itself miss messages under load).
        result["window_utime"] = [window_start, int(time.time() * 1e6)]
        if isinstance(task, Positioning):
            tail = [np.linalg.norm(s.error_px) for s in record.samples[-10:]]
            result["final_error_px"] = float(np.mean(tail)) if tail else None
            result["settle_time_s"] = settled_at
        if isinstance(task, SquareWave):
            result["reference_px"] = task.center.tolist()
        if hasattr(task, "speed"):
            result["speed_m_s"] = task.speed
        return result


def add_arguments(parser) -> None:
    parser.add_argument("--rig", default="powercube7", choices=list(TASKS))
    parser.add_argument("--law", default="ksom", help="the law the running controller uses (for the table)")
    parser.add_argument("--task", default="all", help="task name or 'all'")
    parser.add_argument("--lcm-url")
    parser.add_argument("--json", help="write the results here")


def run(args) -> int:
    url = lcm_url(args.lcm_url)
    if url.startswith("udpm://"):
        require_isolated("rig scenario")
    from .results import print_results
    lc = lcm.LCM(url)
    scenario = Scenario(lc, args.rig, args.law, progress=progress_printer())
    names = TASKS[args.rig] if args.task == "all" else [args.task]
    results = [scenario.run_task(make_task(args.rig, n, scenario.rig.tasks)) for n in names]
    print()
    print_results(results, scenario.rig)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)
    return 0


def progress_printer(period: float = 1.0):
    """Live progress: one line per second (rewritten in place on a terminal)."""
    last = [0.0]
    tty = sys.stdout.isatty()

    def show(task, phase, t, err):
        now = time.monotonic()
        if now - last[0] < period:
            return
        last[0] = now
        text = f"[{task}] {phase:8s} t = {t:6.1f} s  |e| = " + (f"{err:8.3f} px" if err is not None else "   (no features)")
        print(("\r" + text + "   ") if tty else text, end="" if tty else "\n", flush=True)
    return show
