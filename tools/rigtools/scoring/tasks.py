"""The paper's tasks as target trajectories, and the record of a scored
window. No I/O: the scenario tool feeds samples in and publishes what comes
out; every figure is computed by its one definition in `scores`.

Each task has an unscored approach (the target waits at the start point until
the arm has settled there) and a scored phase (positioning: the goal until
settled; line/ellipse: the moving target; square waves: the reference)."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

import rig

from . import scores

TASKS = {"powercube7": ("positioning", "line", "ellipse"), "vertical2": ("square-x", "square-y")}


@dataclass
class Task:
    name: str
    kind: int                 # rig.target_t.TASK_SPACE or IMAGE
    start: np.ndarray
    duration: float | None    # scored phase length; None: until settled (or timeout)
    timeout: float
    settle_error_px: float = 0.5
    settle_hold_s: float = 0.5
    approach_error_px: float = 2.0
    approach_timeout: float = 20.0

    def target(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Target value and velocity t seconds into the scored phase."""
        raise NotImplementedError

    def tracked_until_s(self) -> float | None:
        """End of the tracked span (scores.tracked), s into the scored phase;
        None: the whole window."""
        return None


@dataclass
class Positioning(Task):
    goal: np.ndarray = None

    def target(self, t):
        return self.goal, np.zeros(3)


# The line's scored phase ends with the target held this long at the end
# point: the last tracker samples ("final") then show where the arm stopped.
LINE_END_HOLD_S = 1.0


@dataclass
class Line(Task):
    end: np.ndarray = None
    speed: float = 0.02
    hold_s: float = LINE_END_HOLD_S

    def target(self, t):
        length = float(np.linalg.norm(self.end - self.start))
        direction = (self.end - self.start) / length
        s = min(self.speed * t, length)
        velocity = direction * self.speed if self.speed * t < length else np.zeros(3)
        return self.start + direction * s, velocity

    def tracked_until_s(self) -> float:
        """The motion only: the hold at the end point is not tracking."""
        move = float(np.linalg.norm(self.end - self.start)) / self.speed
        return move if self.duration is None else min(move, self.duration)


@dataclass
class Ellipse(Task):
    a: float = 0.2
    b: float = 0.1
    y0: float = 0.5
    z0: float = 0.05
    period: float = 40.0

    def target(self, t):
        w = 2 * math.pi / self.period
        phase = w * t
        pos = np.array([self.a * math.sin(phase), self.y0 + self.b * math.cos(phase), self.z0])
        vel = np.array([self.a * w * math.cos(phase), -self.b * w * math.sin(phase), 0.0])
        return pos, vel


@dataclass
class SquareWave(Task):
    axis: int = 0
    center: np.ndarray = None
    amplitude: float = 15.0
    frequency: float = 0.15

    def level(self, t: float) -> float:
        return 1.0 if math.fmod(t * self.frequency, 1.0) < 0.5 else -1.0

    def target(self, t):
        value = np.array(self.center, dtype=float)
        value[self.axis] += self.amplitude * self.level(t)
        return value, np.zeros(2)


def make_task(rig_name: str, name: str, cfg: dict, overrides: dict | None = None) -> Task:
    """A task from config/rigs/<rig>.yaml `tasks:`; overrides from the command line
    (start, goal, from, to, duration)."""
    o = overrides or {}
    if name not in cfg:
        raise KeyError(f"rig {rig_name} has no task '{name}' (has: {', '.join(cfg)})")
    c = cfg[name]
    vec = lambda key, default=None: np.asarray(o.get(key) if o.get(key) is not None else c.get(key, default), float)
    if name == "positioning":
        return Positioning(name, rig.target_t.TASK_SPACE, vec("start"), None, float(o.get("duration") or c.get("timeout_s", 30)),
                           settle_error_px=float(c.get("settle_error_px", 0.5)),
                           settle_hold_s=float(c.get("settle_hold_s", 0.5)), goal=vec("goal"))
    if name == "line":
        start, end = vec("from"), vec("to")
        if o.get("from") is not None:
            start = np.asarray(o["from"], float)
        if o.get("to") is not None:
            end = np.asarray(o["to"], float)
        speed = float(c.get("speed_m_s", 0.02))
        duration = float(o.get("duration") or np.linalg.norm(end - start) / speed + LINE_END_HOLD_S)
        return Line(name, rig.target_t.TASK_SPACE, start, duration, duration, end=end, speed=speed)
    if name == "ellipse":
        e = Ellipse(name, rig.target_t.TASK_SPACE, np.zeros(3), None, 0.0, a=float(c["a"]), b=float(c["b"]),
                    y0=float(c["y0"]), z0=float(c["z0"]), period=float(c.get("period_s", 40)))
        e.start = e.target(0.0)[0]
        e.duration = e.timeout = float(o.get("duration") or e.period)
        return e
    if name in ("square-x", "square-y"):
        duration = float(o.get("duration") or c.get("duration_s", 20))
        return SquareWave(name, rig.target_t.IMAGE, np.asarray(c.get("start_px", c["center_px"]), float), duration,
                          duration, approach_error_px=3.0, approach_timeout=8.0, axis=int(c["axis"]),
                          center=np.asarray(c["center_px"], float), amplitude=float(c["amplitude_px"]),
                          frequency=float(c["frequency_hz"]))
    raise KeyError(f"unknown task '{name}'")


# A task file (`rig run --tasks FILE`): YAML or JSON, a list under `tasks:` of
#   {name: rline1, task: line, from: [x, y, z], to: [x, y, z]}
#   {name: rpos1, task: positioning, start: [x, y, z], goal: [x, y, z]}
# each a task of the rig file with its points replaced (and, optionally, `duration`).
TASK_FILE_KEYS = {"line": ("from", "to"), "positioning": ("start", "goal")}


def load_task_file(rig_name: str, path, cfg: dict, duration: float | None = None) -> list[Task]:
    """The tasks of a task file, in its order, each named as the file names it; `duration`
    (the command line's) for the entries that give none, as make_task reads it."""
    from rigcommon.config import ConfigError, load_yaml
    entries = load_yaml(path).get("tasks")
    if not isinstance(entries, list) or not entries:
        raise ConfigError(f"{path}: expected a non-empty list under 'tasks:'")
    out, names = [], set()
    for k, e in enumerate(entries):
        where = f"{path}: tasks[{k}]"
        if not isinstance(e, dict):
            raise ConfigError(f"{where}: expected a mapping with name, task and its points")
        kind, name = e.get("task"), e.get("name")
        if kind not in TASK_FILE_KEYS or kind not in cfg:
            kinds = [t for t in TASK_FILE_KEYS if t in cfg]
            raise ConfigError(f"{where}: task must be one of {', '.join(kinds)}, not {kind!r}" if kinds else
                              f"{where}: rig {rig_name} has no line or positioning task to run from a file")
        if not isinstance(name, str) or not name or name in names:
            raise ConfigError(f"{where}: needs a name of its own (got {name!r})")
        unknown = set(e) - {"name", "task", "duration", *TASK_FILE_KEYS[kind]}
        if unknown:
            raise ConfigError(f"{where}: unknown key(s) {', '.join(sorted(unknown))}")
        overrides = {}
        for key in TASK_FILE_KEYS[kind]:
            value = e.get(key)
            if (not isinstance(value, list) or len(value) != 3
                    or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
                               for x in value)):
                raise ConfigError(f"{where}: {key} must be a point [x, y, z] in m, got {value!r}")
            overrides[key] = value
        if "duration" in e:
            d = e["duration"]
            if isinstance(d, bool) or not isinstance(d, (int, float)) or not d > 0:
                raise ConfigError(f"{where}: duration must be a positive number of seconds, got {d!r}")
            overrides["duration"] = d
        elif duration is not None:
            overrides["duration"] = duration
        a, b = (np.asarray(overrides[key], float) for key in TASK_FILE_KEYS[kind])
        if np.linalg.norm(b - a) == 0:
            raise ConfigError(f"{where}: {' and '.join(TASK_FILE_KEYS[kind])} are the same point")
        task = make_task(rig_name, kind, cfg, overrides)
        task.name = name
        names.add(name)
        out.append(task)
    return out


@dataclass
class Sample:
    """One tracker sample: the features of one image pair (scores: "tracker sample")."""
    utime: int                # when its images were taken (the newest source_utime), µs
    error_px: np.ndarray      # target − end effector (vertical2: reference − end effector), px


@dataclass
class TruthSample:
    """One SIM_TRUTH message (scores: "truth sample")."""
    utime: int                # the frame's instant, µs
    error_mm: float | None    # |tip − target| of that instant, mm
    position: np.ndarray      # rad
    velocity: np.ndarray      # rad/s


@dataclass
class TaskRecord:
    """Everything received during one task's scored phase, and the window
    [start_us, end_us] that says which of it is scored (scores.in_window).
    end_us is None while the phase runs."""
    task: Task
    start_us: int = 0
    end_us: int | None = None
    samples: list[Sample] = field(default_factory=list)
    truth: list[TruthSample] = field(default_factory=list)
    features: list[tuple[int, np.ndarray]] = field(default_factory=list)    # (image utime, ee features)
    lost: dict[str, int] = field(default_factory=dict)

    def t(self, utime) -> np.ndarray:
        """Time into the window, s, of utimes (µs)."""
        return (np.asarray(utime, dtype=np.int64) - self.start_us) / 1e6

    def scored(self, items: list) -> list:
        """The items (each with a .utime or a leading utime) inside the window,
        in the order of their instants (not of their arrival)."""
        if not items:
            return []
        utime = [i.utime if hasattr(i, "utime") else i[0] for i in items]
        end = self.end_us if self.end_us is not None else np.iinfo(np.int64).max
        keep = scores.in_window(utime, self.start_us, end)
        return [items[k] for k in np.argsort(utime, kind="stable") if keep[k]]

    def settled_at(self) -> float | None:
        """Settle time of the window so far (scores.settle_time_s)."""
        samples = self.scored(self.samples)
        return scores.settle_time_s(self.t([s.utime for s in samples]),
                                    [scores.error_norm_px(s.error_px) for s in samples],
                                    self.task.settle_error_px, self.task.settle_hold_s)

    def results(self, rig_name: str, law: str, joints) -> dict:
        """The window's figures, each from its one definition in scores."""
        samples, truth = self.scored(self.samples), self.scored(self.truth)
        norms = np.array([scores.error_norm_px(s.error_px) for s in samples])
        until = self.task.tracked_until_s()
        span = scores.tracked(self.t([s.utime for s in samples]), until)
        truth_span = scores.tracked(self.t([s.utime for s in truth]), until)
        q = np.array([s.position for s in truth]) if truth else np.zeros((0, len(joints)))
        qd = np.array([s.velocity for s in truth]) if truth else np.zeros((0, len(joints)))
        out = {
            "task": self.task.name, "rig": rig_name, "law": law,
            "final_error_px": scores.final_error_px(norms),
            "rms_error_px": scores.rms_error_px(norms[span]),
            "rms_error_mm": scores.rms_error_mm([s.error_mm for s, k in zip(truth, truth_span) if k]),
            "max_error_px": scores.max_error_px(norms[span]),
            "settle_time_s": self.settled_at() if isinstance(self.task, Positioning) else None,
            "min_joint_limit_margin_rad": scores.joint_limit_margin_rad(q, [j.min for j in joints],
                                                                        [j.max for j in joints]),
            "max_joint_speed_ratio": scores.joint_speed_ratio(qd, [j.max_velocity for j in joints]),
            "messages_lost": dict(self.lost),
            "samples": len(samples),
            "scores": scores.VERSION,
        }
        if until is not None:
            out["tracked_s"] = until
        if isinstance(self.task, SquareWave):
            feats = self.scored(self.features)
            out.update(scores.square_wave_metrics(self.t([f[0] for f in feats]),
                                                  [f[1][self.task.axis] for f in feats],
                                                  self.task.center[self.task.axis], self.task.amplitude,
                                                  self.task.frequency, self.task.level))
        return out
