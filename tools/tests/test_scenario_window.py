"""The scenario's scored window against a stand-in bus whose tracker answers
late: every feature whose images were taken inside the window is scored, the
ones still in flight from the approach are not (the window-end race of issue
16: the record used to close before the last features of the window arrived)."""
import math
import time

import numpy as np
import pytest

import rig
from rigcommon.config import channel
from rigtools.scoring import scores
from rigtools.scoring.scenario import Scenario
from rigtools.scoring.tasks import make_task

FRAME_S = 0.01        # images every 10 ms ...
LATENCY_S = 0.03      # ... their features 30 ms later: three always in flight


class LateTracker:
    """In place of lcm.LCM: frames at FRAME_S on the wall clock, SIM_TRUTH at
    once, VISION_FEATURES LATENCY_S later. The target − end effector error of
    frame k is 1 + 0.01 k px during the scored phase (0.1 px before it)."""

    def __init__(self):
        self.handlers, self.queue, self.frames = {}, [], []    # frames: (image utime, |e|, mm)
        self.scored, self.k = False, 0
        self.next_frame = time.monotonic()

    def subscribe(self, ch, handler):
        self.handlers[ch] = handler

        class Subscription:
            def set_queue_capacity(self, n):
                pass
        return Subscription()

    def publish(self, ch, data):
        if ch == channel("target"):
            self.scored = rig.target_t.decode(data).phase == "scored"

    def _frame(self, now):
        utime = int((time.time() - (now - self.next_frame)) * 1e6)
        err = 1.0 + 0.01 * self.k if self.scored else 0.1
        f = rig.vision_features_t()
        f.utime, f.seq, f.n_cameras, f.source_utime, f.source_seq = utime + int(LATENCY_S * 1e6), self.k, 2, \
            [utime, utime], [self.k, self.k]
        f.paired, f.n, f.ee, f.target = True, 4, [100.0, 100.0, 100.0, 100.0], [100.0 + err, 100.0, 100.0, 100.0]
        f.ee_valid, f.target_valid = [True, True], self.target_seen()
        f.ee_area = f.target_area = [10.0, 10.0]
        f.ee_xyz = f.target_xyz = [0.0, 0.0, 0.0]
        t = rig.sim_truth_t()
        t.utime, t.seq, t.n, t.position, t.velocity = utime, self.k, 7, [0.1] * 7, [0.0] * 7
        t.tip, t.target, t.n_pixels = [0.0, 0.5, 0.0], [0.002 * err, 0.5, 0.0], 4
        t.ee_pixel = t.target_pixel = [0.0] * 4
        t.ee_visible = True
        self.frames.append((utime, err, 2.0 * err))
        self.queue.append((self.next_frame, channel("truth"), t.encode()))
        self.queue.append((self.next_frame + LATENCY_S, channel("features"), f.encode()))
        self.queue.sort(key=lambda q: q[0])
        self.k += 1
        self.next_frame += FRAME_S

    def target_seen(self) -> list[bool]:
        return [True, True]

    def handle_timeout(self, ms):
        deadline = time.monotonic() + ms / 1000
        while True:
            now = time.monotonic()
            while self.next_frame <= now:
                self._frame(now)
            due = [q for q in self.queue if q[0] <= now]
            if due:
                self.queue = self.queue[len(due):]
                for _, ch, data in due:
                    self.handlers[ch](ch, data)
                return len(due)
            if now >= deadline:
                return 0
            time.sleep(max(0.0, min(deadline, self.next_frame, self.queue[0][0] if self.queue else deadline) - now))


def test_every_feature_imaged_in_the_window_is_scored_however_late():
    bus = LateTracker()
    scenario = Scenario(bus, "powercube7", "ksom")
    task = make_task("powercube7", "ellipse", scenario.rig.tasks, {"duration": 0.5})
    result = scenario.run_task(task)
    start, end = result["window_utime"]
    inside = [f for f in bus.frames if start <= f[0] <= end]
    assert len(inside) >= 40
    # the window's last images were still in flight when the phase ended
    assert any(f[0] > end - LATENCY_S * 1e6 for f in inside)
    assert result["samples"] == len(inside)
    norms = [f[1] for f in inside]
    assert result["max_error_px"] == pytest.approx(norms[-1])
    assert result["final_error_px"] == pytest.approx(scores.final_error_px(norms))
    assert result["rms_error_px"] == pytest.approx(math.sqrt(np.mean(np.square(norms))))
    assert result["rms_error_mm"] == pytest.approx(math.sqrt(np.mean(np.square([f[2] for f in inside]))))


def test_a_vertical2_sample_is_scored_against_the_reference_of_its_instant():
    scenario = Scenario(LateTracker(), "vertical2", "pd")
    assert scenario.reference_at(100) is None
    scenario.set_reference(1_000, [95.0, 15.0])
    scenario.set_reference(2_000, [65.0, 15.0])       # the square wave steps at utime 2000
    f = rig.vision_features_t()
    f.n_cameras, f.source_utime, f.n, f.ee_valid = 1, [1_990], 2, [True]
    f.ee = list(np.array([90.0, 15.0]) + scenario.origin)
    assert scenario.error_of(f).tolist() == [5.0, 0.0]            # imaged before the step, arrived after it
    f.source_utime = [2_010]
    assert scenario.error_of(f).tolist() == [-25.0, 0.0]
    assert scenario.reference_at(500).tolist() == [95.0, 15.0]    # older than every set point: the oldest


class HiddenTargetTracker(LateTracker):
    """The tracker of the rpos3 approach in make reproduce: the arm hides the
    target from the left camera, the right camera and the end effector are seen."""

    def target_seen(self) -> list[bool]:
        return [False, True]


def test_an_approach_that_never_sees_the_target_says_which_camera_lost_it():
    scenario = Scenario(HiddenTargetTracker(), "powercube7", "ksom")
    task = make_task("powercube7", "positioning", scenario.rig.tasks)
    task.approach_timeout = 0.3
    task.timeout = 0.3
    result = scenario.run_task(task)
    assert result["approach"]["reached"] is False and result["approach"]["error_px"] is None
    assert result["approach"]["unseen"] == ["left camera: no target"]
