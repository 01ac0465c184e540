"""The simulator core: physics, emulated modules, cameras, ground truth.

No bus or LCM I/O here (sim_arm.main does that): the core steps the
physics, renders images into rig.image_t messages, builds rig.sim_truth_t
and takes TARGET messages, so tests drive it directly.

Per physics step, under the module lock (ModuleBus calls module.handle()
under the same lock, from sim_arm's loop or its own thread): read each module's `drive`; command
pybullet (velocity -> VELOCITY_CONTROL with the module's limited velocity,
current -> TORQUE_CONTROL with k_t·I, hold -> VELOCITY_CONTROL to zero with
the brake torque); step; feed the measured joint back with module.update().
"""
from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field

import numpy as np

import rig as rigtypes
from rigcommon.config import ConfigError, reject_unknown_keys
from rigcommon.kinematics import PowerCube7, Vertical2

from .camera_render import SensorEffects
from .cameras import CameraSet, Snapshot
from .pacing import Pacer
from .powercube_module import EmulatedModule
from .world import TORQUE, VELOCITY, World


@dataclass
class SimSettings:
    time_step: float = 1e-3
    max_lag: float = 0.05
    gravity: bool = True
    velocity_motor_torque: float | None = None
    hold_torque: float = 20.0
    watchdog_timeout: float = 0.1
    homing_time: float = 0.05
    start_homed: bool = False
    bus_bandwidth_model: bool = True
    initial_deg: list | None = None
    initial_px: list | None = None
    spot_supersample: int = 4
    backdrop: list = field(default_factory=lambda: [20, 20, 20])
    render_process: bool = True
    renderer: str = "flat"
    sensor: SensorEffects = field(default_factory=SensorEffects)
    seed: int = 0

    @classmethod
    def from_config(cls, cfg: dict, where: str = "config/sim.yaml") -> "SimSettings":
        reject_unknown_keys(cls, cfg, where)
        kw = dict(cfg)
        kw["sensor"] = SensorEffects.from_config(cfg.get("sensor"))
        try:
            out = cls(**kw)
            if out.renderer not in ("flat", "tinyrenderer"):
                raise ValueError(f"renderer must be flat or tinyrenderer, not {out.renderer!r}")
            for name in ("time_step", "max_lag", "hold_torque", "watchdog_timeout"):
                value = float(getattr(out, name))
                if not value > 0:
                    raise ValueError(f"{name} must be > 0")
                setattr(out, name, value)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"{where}: {exc}") from None
        return out


def centred_to_raw(rig, centred) -> np.ndarray:
    """Seed 2's centred image coordinates to raw pixel coordinates (vertical2)."""
    frame = rig.image_frame or {}
    origin = np.asarray(frame.get("origin_px", [rig.cameras[0].cx, rig.cameras[0].cy]), float)
    rot = np.asarray(frame.get("rotation", [[1, 0], [0, 1]]), float)
    return origin + rot.T @ np.asarray(centred, float)


def initial_joints(rig, settings: SimSettings) -> np.ndarray:
    if settings.initial_deg is not None:
        q = np.radians(np.asarray(settings.initial_deg, float))
        if q.size != len(rig.joints):
            raise ConfigError(f"sim.yaml: initial_deg needs {len(rig.joints)} values")
        return q
    if isinstance(rig.robot, Vertical2) and settings.initial_px is not None:
        p = rig.cameras[0].point_on_plane(centred_to_raw(rig, settings.initial_px))
        try:
            return rig.robot.inverse(p[0], p[2])
        except ValueError as exc:
            raise ConfigError(f"sim.yaml: initial_px {settings.initial_px}: {exc}") from None
    return np.asarray(getattr(rig.robot, "home", np.zeros(len(rig.joints))), float)[: len(rig.joints)]


def parse_windows(texts) -> list[tuple[float, float]]:
    """'START:END' (sim seconds) strings to windows; END may be empty (forever)."""
    out = []
    for text in texts or []:
        start, sep, end = str(text).partition(":")
        try:
            window = (float(start), float(end) if end else math.inf)
        except ValueError:
            raise ValueError(f"bad time window '{text}' (want START:END in seconds)") from None
        if not sep or window[1] <= window[0]:
            raise ValueError(f"bad time window '{text}' (want START:END with END > START)")
        out.append(window)
    return out


class Simulator:
    def __init__(self, rig, settings: SimSettings, gui: bool = False,
                 hide_led_windows=(), lock=None):
        self.rig, self.settings = rig, settings
        q0 = initial_joints(rig, settings)
        torque = settings.velocity_motor_torque
        self.world = World(rig, time_step=settings.time_step, gui=gui, gravity=settings.gravity,
                           velocity_motor_torque=None if torque is None else [float(torque)] * len(rig.joints),
                           initial_q=q0)
        self.n = self.world.n
        self.modules = [EmulatedModule(j, watchdog_timeout=settings.watchdog_timeout, position=float(q),
                                       homed=settings.start_homed, homing_time=settings.homing_time)
                        for j, q in zip(rig.joints, q0)]
        self.lock = lock or threading.RLock()
        self.hold_forces = np.full(self.n, settings.hold_torque)
        self.k_t = np.array([j.torque_constant for j in rig.joints])
        self.i_max = np.array([j.max_current for j in rig.joints])
        self._k_t, self._i_max = self.k_t.tolist(), self.i_max.tolist()
        self.cameras = CameraSet(rig, self.world, settings)
        self.pacer = Pacer(time_step=settings.time_step, max_lag=settings.max_lag)
        self.next_render = [0.0] * len(rig.cameras)
        self.truth_seq = 0
        self.hide_led_windows = list(hide_led_windows)
        self.led_dark = False            # toggled at run time by SIGUSR1 (fault injection)
        self.target_image: np.ndarray | None = None     # vertical2: raw pixel set point
        self.target_world = np.full(3, np.nan)
        self.targets_accepted = self.targets_rejected = 0
        self.q, self.qd = self.world.joint_state()
        self.step_seconds = 0.0                         # wall time spent stepping (stats)
        with self.lock:
            for m, q in zip(self.modules, self.q):
                m.update(self.pacer.wall_of(0.0), float(q), 0.0)

    def close(self) -> None:
        self.world.close()

    @property
    def sim_time(self) -> float:
        return self.pacer.sim_time

    # --- physics -------------------------------------------------------------
    def step(self, n: int = 1) -> None:
        t0 = time.perf_counter()
        world = self.world
        for _ in range(n):
            modes, values, forces = [], [], self.hold_forces.copy()
            with self.lock:
                drives = [m.drive for m in self.modules]
            for i, d in enumerate(drives):
                if d.kind == "current":
                    modes.append(TORQUE)
                    values.append(d.torque)
                elif d.kind == "velocity":
                    modes.append(VELOCITY)
                    values.append(d.velocity)
                    forces[i] = world.motor_torque[i]
                else:
                    modes.append(VELOCITY)
                    values.append(0.0)
            world.command(modes, values, forces)
            world.step()
            self.pacer.stepped()
            q, qd, applied = world.joint_state_and_torque()
            # plain floats: np.clip on a scalar costs ~5 µs, 7 joints × 1 kHz (5 % of a core)
            current = [d.current if d.kind == "current"
                       else min(imax, max(-imax, tau / k)) if d.kind == "velocity" else 0.0
                       for d, tau, k, imax in zip(drives, applied.tolist(), self._k_t, self._i_max)]
            now = self.pacer.wall_of(self.pacer.sim_time)
            with self.lock:
                for m, qi, vi, ci in zip(self.modules, q, qd, current):
                    m.update(now, float(qi), float(vi), ci)
            self.q, self.qd = q, qd
        self.step_seconds += time.perf_counter() - t0

    # --- cameras -------------------------------------------------------------
    def led_visible(self, sim_time: float | None = None) -> bool:
        t = self.sim_time if sim_time is None else sim_time
        return not self.led_dark and not any(a <= t < b for a, b in self.hide_led_windows)

    def tip(self) -> np.ndarray:
        return self.rig.robot.tip(self.q)

    def due_cameras(self) -> list[int]:
        """Cameras whose next frame time has come; schedules the following one."""
        due = []
        for i, cam in enumerate(self.rig.cameras):
            if self.sim_time + 1e-9 >= self.next_render[i]:
                due.append(i)
                period = 1.0 / cam.rate_hz
                self.next_render[i] += period
                if self.next_render[i] <= self.sim_time:   # fell behind: no burst of old frames
                    self.next_render[i] = self.sim_time + period
        return due

    def render(self, i: int, utime: int) -> "rigtypes.image_t":
        """Camera i's image of the current state (in-process rendering)."""
        return self.cameras.render(i, utime, self.q, self.led_visible())

    def snapshot(self, cameras: list[int], utime: int) -> Snapshot:
        """The state a render worker needs to draw these cameras now."""
        target = self.world.target_position if self.world.has_target else np.full(3, np.nan)
        return Snapshot(cameras=list(cameras), utime=utime, q=[float(x) for x in self.q],
                        target=[float(x) for x in target], led_visible=self.led_visible())

    # --- truth and targets ---------------------------------------------------
    def truth(self, utime: int) -> "rigtypes.sim_truth_t":
        msg = rigtypes.sim_truth_t()
        msg.utime, msg.seq, msg.sim_time = utime, self.truth_seq, self.sim_time
        self.truth_seq += 1
        msg.n = self.n
        msg.position = [float(x) for x in self.q]
        msg.velocity = [float(x) for x in self.qd]
        tip = self.tip()
        msg.tip = [float(x) for x in tip]
        target = self.world.target_position if self.world.has_target else self.target_world
        msg.target = [float(x) for x in target]
        ee, tg = [], []
        for k, cam in enumerate(self.rig.cameras):
            ee += [float(x) for x in cam.project(tip)]
            if self.target_image is not None and k == 0:
                tg += [float(x) for x in self.target_image]
            elif np.all(np.isfinite(target)):
                tg += [float(x) for x in cam.project(target)]
            else:
                tg += [math.nan, math.nan]
        msg.n_pixels = len(ee)
        msg.ee_pixel, msg.target_pixel = ee, tg
        msg.ee_visible = self.led_visible()
        return msg

    def on_target(self, msg) -> bool:
        """TARGET: a task-space point moves the target LED (powercube7); an image
        set point (vertical2) is recorded for the ground truth. Returns accepted."""
        values = np.asarray(msg.value, dtype=float)
        ok = np.all(np.isfinite(values))
        if ok and msg.kind == rigtypes.target_t.TASK_SPACE and msg.n == 3 and isinstance(self.rig.robot, PowerCube7):
            self.world.set_target(values)
        elif ok and msg.kind == rigtypes.target_t.IMAGE and msg.n == 2 and isinstance(self.rig.robot, Vertical2):
            self.target_image = centred_to_raw(self.rig, values)
            self.target_world = self.rig.cameras[0].point_on_plane(self.target_image)
        else:
            self.targets_rejected += 1
            return False
        self.targets_accepted += 1
        return True
