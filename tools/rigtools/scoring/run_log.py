"""A run's LCM log as arrays per task: what the report (and reproduction)
plot. Tasks are segmented by the scenario's TARGET messages (task, phase)."""
from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np

import rig
from rigcommon.config import channel

from ..messages import read_log
from .scores import error_norm_px


@dataclass
class TaskSeries:
    task: str
    t: dict[str, list] = field(default_factory=lambda: defaultdict(list))   # per stream: times, s
    v: dict[str, list] = field(default_factory=lambda: defaultdict(list))   # per stream: values

    def add(self, stream: str, t: float, value) -> None:
        self.t[stream].append(t)
        self.v[stream].append(value)

    def array(self, stream: str) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(self.t.get(stream, []), float), np.asarray(self.v.get(stream, []), float)


def load_run(log_path, phase: str = "scored") -> dict[str, TaskSeries]:
    """Series per task during `phase`: features ee/target (px), error norm (px),
    truth tip/target (m), joints q/qd (rad), reference (target values)."""
    ch_target, ch_feat, ch_truth = channel("target"), channel("features"), channel("truth")
    tasks: dict[str, TaskSeries] = {}
    current, t0 = None, None
    for event in read_log(log_path):
        if event.channel == ch_target:
            msg = rig.target_t.decode(event.data)
            if msg.phase != phase:
                current = None
                continue
            series = tasks.setdefault(msg.task, TaskSeries(msg.task))
            if current is not series:
                current, t0 = series, event.timestamp - msg.task_time * 1e6
            series.add("reference", (event.timestamp - t0) / 1e6, list(msg.value))
            continue
        if current is None:
            continue
        t = (event.timestamp - t0) / 1e6
        if event.channel == ch_feat:
            msg = rig.vision_features_t.decode(event.data)
            if all(msg.ee_valid):
                current.add("ee", t, list(msg.ee))
            if all(msg.target_valid) and all(msg.ee_valid):
                current.add("target_px", t, list(msg.target))
                current.add("error", t, error_norm_px(np.subtract(msg.target, msg.ee)))
        elif event.channel == ch_truth:
            msg = rig.sim_truth_t.decode(event.data)
            current.add("q", t, list(msg.position))
            current.add("qd", t, list(msg.velocity))
            current.add("tip", t, list(msg.tip))
            current.add("target_m", t, list(msg.target))
    return tasks
