"""One emulated PowerCube module: a pure state machine, no I/O, no clock.

The protocol side is `handle(msg, now) -> replies`; the physics side reads
`drive` (what the joint should do) and feeds back the measured joint with
`update(now, position, velocity[, current])`. Frames use powercube.codec,
the one definition of the protocol shared with the bridge.

Physics contract (call order per physics step):
    d = module.drive
    d.kind == "velocity": make the joint follow d.velocity (rad/s; the module
                          already applied its velocity and acceleration limits,
                          also in ramp/step modes);
    d.kind == "current":  apply torque d.torque = k_t * d.current (N·m; the
                          current is already clipped to MaxCur, CURLIMIT set);
    d.kind == "hold":     halted, idle or homing: hold the joint where it is
                          (brake); d.halted tells whether the module is halted;
    ... step the physics ...
    module.update(t, measured_position, measured_velocity, measured_current)

Behaviour (powercube-protocol.md §0, §9):
* Halt, ERROR and a missing HOME_OK refuse motion (the ack still comes, with
  NOT_OK in its short state) until Reset / Home;
* velocity mode ramps towards the commanded velocity at MaxAcc, clipped to
  MaxVel; FRAMP uses a trapezoid with the ramp velocity/acceleration (capped by
  MaxVel/MaxAcc); FSTEP moves at constant velocity to arrive in the given time;
* FCUR clips to MaxCur and sets CURLIMIT while clipping;
* leaving [MinPos, MaxPos] (+1 mrad) while moving outwards sets ERROR|BEYOND_SOFT|HALTED
  (after a Reset, motion back inside is allowed);
* watchdog (the rig's own choice, no source documents it): armed by the first
  0x07 refresh, expires after `watchdog_timeout` s without one and sets
  ERROR|COMM_ERROR|HALTED; Reset disarms it until the next refresh;
* config bit SYNC_MOTION (0x39): motion commands wait for the 0x0F broadcast;
* homing takes `homing_time` s without moving (the emulated encoder is
  absolute) and then sets HOME_OK.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from powercube import codec as c
from powercube import ids

_ERROR_BITS = (c.ST_ERROR | c.ST_HALTED | c.ST_COMM_ERROR | c.ST_BEYOND_SOFT | c.ST_CURLIMIT
               | c.STATE_BITS["TOW_ERROR"])
_EPS_V = 1e-6                # rad/s: a commanded velocity below this is zero
MOVING_SPEED = 1e-3          # rad/s: a measured joint faster than this moves (MOTION; pushing past a limit)
SOFT_LIMIT_TOLERANCE = 1e-3  # rad: a ramp ending exactly on a limit may overshoot by a hair
RAMP_ARRIVED = 1e-4          # rad: a ramp this close to its target, able to stop within a step, ends there
MIN_RAMP_STEP_S = 1e-3       # s: the step that stop is judged over when update() comes faster
RAMP_STEADY_TOLERANCE = 1e-9  # rad/s: at the ramp velocity (RAMP_STEADY) within rounding
# Identity of an emulated module (a real one reports its own).
FIRMWARE_VERSION = 0x3518    # a version that has parameter 0x62 (fw >= 0x2518, not 0x3500..0x3517)
SERIAL_BASE = 10000          # serial number: this + module id
GEAR_RATIO = 100.0


@dataclass(frozen=True)
class Drive:
    kind: str                 # "velocity" | "current" | "hold"
    velocity: float = 0.0     # rad/s (kind velocity)
    current: float = 0.0      # A after the MaxCur clip (kind current)
    torque: float = 0.0       # N·m = k_t * current
    target_position: float | None = None  # ramp/step target (rad), else None
    halted: bool = False


class EmulatedModule:
    """A PowerCube module for one configured joint (rigcommon.kinematics.Joint)."""

    def __init__(self, joint, watchdog_timeout: float = 0.1, position: float = 0.0,
                 homed: bool = False, serial: int | None = None, version: int = FIRMWARE_VERSION,
                 homing_time: float = 0.05, config: int = 0, gear_ratio: float = GEAR_RATIO):
        self.joint = joint
        self.module_id = joint.module_id
        self.watchdog_timeout = float(watchdog_timeout)
        self.serial = serial if serial is not None else SERIAL_BASE + joint.module_id
        self.version = version
        self.homing_time = homing_time
        self.params = {
            c.P_MIN_POS: joint.min, c.P_MAX_POS: joint.max,
            c.P_MAX_VEL: joint.max_velocity, c.P_MAX_ACC: joint.max_acceleration,
            c.P_MAX_CUR: joint.max_current,
            c.P_RAMP_VEL: joint.max_velocity, c.P_RAMP_ACC: joint.max_acceleration,
            c.P_CONFIG: config, c.P_DIO: 0,
        }
        self.gear_ratio = gear_ratio
        self.position = float(position)   # measured, from update()
        self.velocity = 0.0
        self.measured_current: float | None = None
        self.flags = c.ST_HOME_OK if homed else 0   # sticky bits: errors, HOME_OK, CURLIMIT
        self.mode = "idle"                # idle|homing|velocity|current|ramp|step
        self._v_target = 0.0              # velocity mode, after MaxVel
        self._v_out = 0.0                 # commanded velocity after the accel ramp
        self._current = 0.0               # current mode, after MaxCur
        self._target: float | None = None
        self._step_end = 0.0
        self._homing_done = 0.0
        self._pending: c.SetMotion | None = None
        self._watchdog_armed = False
        self._last_refresh = 0.0
        self._last_update: float | None = None
        self.heard_until: float | None = None   # set by ModuleBus: every frame sent before it is handled
        self.refused = 0                  # motion commands refused (halted/error/not homed)
        self.handled = 0

    # ------------------------------------------------------------ physics side
    @property
    def drive(self) -> Drive:
        halted = bool(self.flags & (c.ST_HALTED | c.ST_ERROR))
        if halted or self.mode in ("idle", "homing"):
            return Drive("hold", halted=halted)
        if self.mode == "current":
            return Drive("current", current=self._current,
                         torque=self.joint.torque_constant * self._current)
        return Drive("velocity", velocity=self._v_out, target_position=self._target)

    def update(self, now: float, position: float, velocity: float,
               current: float | None = None) -> None:
        """Feed back the measured joint and advance the module's profiles to `now`."""
        dt = 0.0 if self._last_update is None else max(0.0, now - self._last_update)
        self._last_update = now
        self.position, self.velocity = float(position), float(velocity)
        self.measured_current = current
        self._tick(now)
        self._advance(now, dt)
        self._check_soft_limits()

    def _advance(self, now: float, dt: float) -> None:
        acc = self.params[c.P_MAX_ACC]
        if self.mode == "velocity":
            self._v_out = _toward(self._v_out, self._v_target, acc * dt)
        elif self.mode == "ramp":
            vmax = min(self.params[c.P_RAMP_VEL], self.params[c.P_MAX_VEL])
            amax = min(self.params[c.P_RAMP_ACC], acc)
            err = self._target - self.position
            if abs(err) < RAMP_ARRIVED and abs(self._v_out) <= amax * max(dt, MIN_RAMP_STEP_S):
                self._v_out = 0.0
            else:
                want = math.copysign(min(vmax, math.sqrt(2.0 * amax * abs(err))), err)
                self._v_out = _toward(self._v_out, want, amax * dt)
        elif self.mode == "step":
            if now >= self._step_end:
                self._v_out = 0.0

    def _check_soft_limits(self) -> None:
        if self.flags & c.ST_HALTED:
            return
        lo = self.params[c.P_MIN_POS] - SOFT_LIMIT_TOLERANCE
        hi = self.params[c.P_MAX_POS] + SOFT_LIMIT_TOLERANCE
        push = self._v_out if self.mode != "current" else self._current
        below = self.position < lo and (push < -_EPS_V or self.velocity < -MOVING_SPEED)
        above = self.position > hi and (push > _EPS_V or self.velocity > MOVING_SPEED)
        if below or above:
            self._halt(c.ST_ERROR | c.ST_BEYOND_SOFT)

    def _tick(self, now: float) -> None:
        """Timers that run whether or not the physics is stepping."""
        self._check_watchdog(now)
        if self.mode == "homing" and now >= self._homing_done:
            self.flags |= c.ST_HOME_OK
            self.mode = "idle"

    def _check_watchdog(self, now: float) -> None:
        # Silence can only be judged up to where the bus has been read: a
        # refresh still queued in the socket (emulator descheduled) is not a
        # missed one. A real module hears every frame at once.
        heard = now if self.heard_until is None else min(now, self.heard_until)
        if self._watchdog_armed and heard - self._last_refresh > self.watchdog_timeout:
            self._watchdog_armed = False
            self._halt(c.ST_ERROR | c.ST_COMM_ERROR)

    def excuse(self, absent: float) -> None:
        """The emulator itself was not running for `absent` s (descheduled with the
        whole machine): a real module, which never stops, would have heard the
        refreshes the bridge sent meanwhile, so that time is not the bridge's silence."""
        self._last_refresh += absent

    def _halt(self, extra_flags: int = 0) -> None:
        self.flags |= c.ST_HALTED | extra_flags
        self.mode = "idle"
        self._v_out = self._v_target = self._current = 0.0
        self._target = None
        self._pending = None

    # ------------------------------------------------------------ state
    @property
    def state(self) -> int:
        word = self.flags
        if self.mode == "homing" or abs(self._v_out) > _EPS_V or abs(self.velocity) > MOVING_SPEED:
            word |= c.ST_MOTION
        if self.mode == "ramp":
            if self._v_out == 0.0:
                word |= c.ST_RAMP_END
            elif abs(self._v_out) >= (min(self.params[c.P_RAMP_VEL], self.params[c.P_MAX_VEL])
                                      - RAMP_STEADY_TOLERANCE):
                word |= c.ST_RAMP_STEADY
            else:
                word |= c.ST_RAMP_ACC
        if self.mode == "step" and self._v_out != 0.0:
            word |= c.ST_INPROGRESS
        return word

    @property
    def short_state(self) -> int:
        return c.short_state_of(self.state)

    @property
    def current(self) -> float:
        """Reported actual current (A): measured if the physics gave one, else commanded."""
        if self.measured_current is not None:
            return self.measured_current
        return self._current if self.mode == "current" else 0.0

    @property
    def watchdog_armed(self) -> bool:
        return self._watchdog_armed

    def _param_value(self, pid: int):
        if pid in self.params:
            return self.params[pid]
        return {
            c.P_STATE: lambda: self.state,
            c.P_POSITION: lambda: self.position,
            c.P_VELOCITY: lambda: self.velocity,
            c.P_CURRENT: lambda: self.current,
            c.P_SERIAL: lambda: self.serial,
            c.P_VERSION: lambda: self.version,
            c.P_GEAR_RATIO: lambda: self.gear_ratio,
            c.P_SETUP: lambda: 0,
            c.P_TARGET_POS: lambda: self._target if self._target is not None else self.position,
            c.P_POS_STATE_DIO: lambda: (self.position, self.short_state, c.dio_byte(self.params[c.P_DIO])),
        }[pid]()

    # ------------------------------------------------------------ protocol side
    def handle(self, msg, now: float) -> list:
        """Replies (can.Message) to one host frame; [] if not addressed to this module.

        Raises powercube.codec.DecodeError for a malformed frame addressed here
        (or a malformed broadcast).
        """
        if not ids.addressed_to(msg.arbitration_id, self.module_id):
            return []
        req = c.decode_request(msg)
        self.handled += 1
        self._tick(now)
        return [f.to_message(timestamp=now) for f in self._respond(req, now)]

    def _respond(self, req: c.Request, now: float) -> list[c.Frame]:
        mid = self.module_id
        if isinstance(req, c.Command):
            reply = [] if req.module_id is None else [c.ack_command(mid, req.command)]
            if req.command == c.CMD_RESET:
                self.flags &= ~_ERROR_BITS
                self.mode = "idle"
                self._v_out = self._v_target = self._current = 0.0
                self._target, self._pending = None, None
                self._watchdog_armed = False
            elif req.command == c.CMD_HALT:
                self._halt()
            elif req.command == c.CMD_HOME:
                if self._blocked(homing=True):
                    self.refused += 1
                else:
                    self.flags &= ~c.ST_HOME_OK
                    self.mode = "homing"
                    self._v_out = 0.0
                    self._homing_done = now + self.homing_time
            elif req.command == c.CMD_WATCHDOG:
                self._watchdog_armed = True
                self._last_refresh = now
            elif req.command == c.CMD_START_MOTION:
                if self._pending is not None:
                    pending, self._pending = self._pending, None
                    self._start(pending, now)
            return reply
        if isinstance(req, c.GetParam):
            return [c.ack_get(mid, req.param, self._param_value(req.param))]
        if isinstance(req, c.SetParam):
            if not c.PARAMS[req.param][2] or not self._valid_param(req.param, req.value):
                return []  # refused: no ack, the host times out and reports it
            self.params[req.param] = req.value
            return [c.ack_set(mid, req.param)]
        # SetMotion
        if self._blocked():
            self.refused += 1
        elif self.params[c.P_CONFIG] & c.CFG_SYNC_MOTION:
            self._pending = req
        else:
            self._start(req, now)
        return [c.ack_motion(mid, req.motion, self.position, self.short_state,
                             c.dio_byte(self.params[c.P_DIO]))]

    def _valid_param(self, pid: int, value) -> bool:
        if pid in (c.P_MAX_VEL, c.P_MAX_ACC, c.P_MAX_CUR, c.P_RAMP_VEL, c.P_RAMP_ACC):
            return value > 0.0
        if pid == c.P_MIN_POS:
            return value < self.params[c.P_MAX_POS]
        if pid == c.P_MAX_POS:
            return value > self.params[c.P_MIN_POS]
        return True

    def _blocked(self, homing: bool = False) -> bool:
        if self.flags & (c.ST_HALTED | c.ST_ERROR):
            return True
        return not homing and (not self.flags & c.ST_HOME_OK or self.mode == "homing")

    def _start(self, req: c.SetMotion, now: float) -> None:
        vmax = self.params[c.P_MAX_VEL]
        lo, hi = self.params[c.P_MIN_POS], self.params[c.P_MAX_POS]
        kind = req.kind
        if kind != "current":
            self.flags &= ~c.ST_CURLIMIT
            self._current = 0.0
        if kind == "velocity":
            self._v_target = _clip(req.value, vmax)
            self._target = None
        elif kind == "current":
            imax = self.params[c.P_MAX_CUR]
            self._current = _clip(req.value, imax)
            if abs(req.value) > imax:
                self.flags |= c.ST_CURLIMIT
            else:
                self.flags &= ~c.ST_CURLIMIT
            self._v_out = self._v_target = 0.0
            self._target = None
        elif kind == "ramp":
            self._target = min(max(req.value, lo), hi)
        else:  # step
            self._target = min(max(req.value, lo), hi)
            duration = max(req.time_ms, 1) / 1000.0
            self._v_out = _clip((self._target - self.position) / duration, vmax)
            self._step_end = now + duration
        self.mode = kind


def _clip(value: float, limit: float) -> float:
    return max(-limit, min(limit, value))


def _toward(value: float, goal: float, max_step: float) -> float:
    if abs(goal - value) <= max_step:
        return goal
    return value + math.copysign(max_step, goal - value)
