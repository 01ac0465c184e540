"""The paper's tasks as target trajectories, and their results. No I/O: the
scenario tool feeds samples in and publishes what comes out.

Each task has an unscored approach (the target waits at the start point until
the arm has settled there) and a scored phase (positioning: the goal until
settled; line/ellipse: the moving target; square waves: the reference)."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

import rig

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


@dataclass
class Positioning(Task):
    goal: np.ndarray = None

    def target(self, t):
        return self.goal, np.zeros(3)


@dataclass
class Line(Task):
    end: np.ndarray = None
    speed: float = 0.02

    def target(self, t):
        length = float(np.linalg.norm(self.end - self.start))
        direction = (self.end - self.start) / length
        s = min(self.speed * t, length)
        velocity = direction * self.speed if self.speed * t < length else np.zeros(3)
        return self.start + direction * s, velocity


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
        duration = float(o.get("duration") or np.linalg.norm(end - start) / speed + 1.0)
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


@dataclass
class Sample:
    t: float                  # s into the scored phase
    error_px: np.ndarray      # target − end effector, tracker
    error_mm: float | None    # |tip − target| from SIM_TRUTH, mm


@dataclass
class TaskRecord:
    """Everything measured during one task's scored phase."""
    task: Task
    samples: list[Sample] = field(default_factory=list)
    positions: list[np.ndarray] = field(default_factory=list)    # ARM_STATUS q
    velocities: list[np.ndarray] = field(default_factory=list)   # ARM_STATUS q̇
    references: list[tuple[float, np.ndarray]] = field(default_factory=list)  # (t, reference), square waves
    features: list[tuple[float, np.ndarray]] = field(default_factory=list)    # (t, ee features)
    lost: dict[str, int] = field(default_factory=dict)

    def settled_at(self) -> float | None:
        """First time after which |e| stays below the settle threshold (positioning)."""
        task = self.task
        inside = None
        for s in self.samples:
            if np.linalg.norm(s.error_px) < task.settle_error_px:
                inside = s.t if inside is None else inside
            else:
                inside = None
        return inside

    def results(self, rig_name: str, law: str, joints) -> dict:
        errs = np.array([np.linalg.norm(s.error_px) for s in self.samples]) if self.samples else np.array([np.nan])
        mm = np.array([s.error_mm for s in self.samples if s.error_mm is not None])
        q = np.array(self.positions) if self.positions else np.zeros((0, len(joints)))
        qd = np.array(self.velocities) if self.velocities else np.zeros((0, len(joints)))
        lo = np.array([j.min for j in joints])
        hi = np.array([j.max for j in joints])
        vmax = np.array([j.max_velocity for j in joints])
        out = {
            "task": self.task.name, "rig": rig_name, "law": law,
            "final_error_px": float(errs[-1]),
            "rms_error_px": float(np.sqrt(np.mean(errs ** 2))),
            "rms_error_mm": float(np.sqrt(np.mean(mm ** 2))) if mm.size else None,
            "max_error_px": float(np.max(errs)),
            "settle_time_s": self.settled_at() if isinstance(self.task, Positioning) else None,
            "min_joint_limit_margin_rad": float(np.min(np.minimum(q - lo, hi - q))) if q.size else None,
            "max_joint_speed_ratio": float(np.max(np.abs(qd) / vmax)) if qd.size else None,
            "messages_lost": dict(self.lost),
            "samples": len(self.samples),
        }
        if isinstance(self.task, SquareWave):
            out.update(square_wave_metrics(self.task, self.features))
        return out


def square_wave_metrics(task: SquareWave, features: list[tuple[float, np.ndarray]]) -> dict:
    """Seed 2's figures of merit on the stepped axis: steady-state error (mean
    |error| over the last quarter of each half period), 10–90 % rise time and
    overshoot past the new level, averaged over the steps after the first."""
    if not features:
        return {"steady_state_error_px": None, "rise_time_s": None, "overshoot_px": None}
    t = np.array([f[0] for f in features])
    x = np.array([f[1][task.axis] for f in features])
    half = 0.5 / task.frequency
    steady, rises, overshoots = [], [], []
    k = 1
    while k * half < t[-1]:
        t0, t1 = k * half, min((k + 1) * half, t[-1])
        seg = (t >= t0) & (t < t1)
        if seg.sum() < 5:
            break
        new = task.center[task.axis] + task.amplitude * task.level(t0 + 1e-9)
        old = task.center[task.axis] + task.amplitude * task.level(t0 - 1e-9)
        tail = seg & (t >= t1 - 0.25 * half)
        steady.append(float(np.mean(np.abs(x[tail] - new))))
        sign = np.sign(new - old)
        progress = (x[seg] - old) * sign / abs(new - old)
        ts = t[seg]
        hit10 = ts[np.argmax(progress >= 0.1)] if np.any(progress >= 0.1) else None
        hit90 = ts[np.argmax(progress >= 0.9)] if np.any(progress >= 0.9) else None
        if hit10 is not None and hit90 is not None:
            rises.append(float(hit90 - hit10))
        overshoots.append(float(max(0.0, np.max((x[seg] - new) * sign))))
        k += 1
    mean = lambda v: float(np.mean(v)) if v else None
    return {"steady_state_error_px": mean(steady), "rise_time_s": mean(rises), "overshoot_px": mean(overshoots)}
