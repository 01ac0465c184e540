"""The safety boundary of the rig, I/O-free: which commands are accepted
(`CommandGate`) and what each module is sent every cycle (`SafetyBoundary`).

Time is passed in (monotonic seconds, and wall-clock µs for utime checks),
so every rule is unit-tested without a bus.
"""
from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field

import rig

MODES = {rig.joint_command_t.VELOCITY: "velocity", rig.joint_command_t.TORQUE: "torque",
         rig.joint_command_t.CURRENT: "current", rig.joint_command_t.POSITION: "position"}
REASONS = ("before_first_status", "start_guard", "session", "stale", "joint_count",
           "unknown_mode", "not_finite", "out_of_range")
RANGE_TOLERANCE = 1e-9   # relative: a controller saturating exactly at a limit is inside it


@dataclass(frozen=True)
class Settings:
    """config/bridge.yaml section of one rig."""
    cycle_hz: float = 100.0
    ack_wait_fraction: float = 0.6
    module_timeout_s: float = 0.05
    command_timeout_s: float = 0.1
    staleness_s: float = 0.5
    start_guard_s: float = 0.25
    joint_limit_margin_deg: float = 2.0
    velocity_scale: float = 1.0
    current_scale: float = 1.0
    limit_braking_gain: float = 5.0
    limit_deceleration_fraction: float = 0.5
    # current / torque mode: the stopping point is planned this much later (the joint carried on at
    # its speed), so that a next cycle or brake command that comes late still stops it in time
    limit_reaction_s: float = 0.0
    overspeed_fraction: float = 0.8   # current mode: no push along the motion above this share of max velocity
    velocity_window_s: float = 0.005  # velocity from positions (no velocity poll): difference over this
    poll: tuple = ("velocity", "current")
    polls_per_cycle: int = 14
    state_poll_period_s: float = 0.1
    module_watchdog_s: float = 0.06   # the modules' watchdog: a refresh every cycle, the cycle at most half of it
    max_value_age_s: float = 0.015    # a published value older than this (or a cycle this late): STALE
    startup_timeout_s: float = 0.1
    startup_retries: int = 3
    homing_timeout_s: float = 10.0
    limit_check_tolerance: float = 1e-4
    traffic_period_s: float = 0.0     # CAN_TRAFFIC batch period (0: every cycle)

    @classmethod
    def from_config(cls, cfg: dict, where: str = "config/bridge.yaml") -> "Settings":
        from rigcommon.config import ConfigError, reject_unknown_keys
        reject_unknown_keys(cls, cfg, where)
        values = dict(cfg)
        for key, value in values.items():   # numbers must be numbers: a list or a string is a typo
            default = cls.__dataclass_fields__[key].default
            if isinstance(default, (int, float)) and (isinstance(value, bool) or not isinstance(value, (int, float))):
                raise ConfigError(f"{where}: {key}: expected a number, got {value!r}")
            if isinstance(default, int) and not isinstance(default, bool) and not isinstance(value, int):
                raise ConfigError(f"{where}: {key}: expected an integer, got {value!r}")
        if "poll" in values:
            values["poll"] = tuple(values["poll"])
            bad = set(values["poll"]) - {"velocity", "current"}
            if bad:
                raise ConfigError(f"{where}: poll may list velocity, current; not {sorted(bad)}")
        try:
            s = cls(**values)
        except TypeError as exc:
            raise ConfigError(f"{where}: {exc}") from None
        if s.cycle_hz <= 0 or s.command_timeout_s <= 0 or s.module_timeout_s <= 0:
            raise ConfigError(f"{where}: cycle_hz and timeouts must be positive")
        if s.period > 0.5 * s.module_watchdog_s:
            raise ConfigError(f"{where}: the cycle ({1e3 * s.period:g} ms) refreshes the module watchdog: "
                              f"it must be at most half of module_watchdog_s ({1e3 * s.module_watchdog_s:g} ms)")
        if not 0 < s.ack_wait_fraction < 1:
            raise ConfigError(f"{where}: ack_wait_fraction must be in (0, 1): the cycle needs time to publish")
        if s.limit_reaction_s < 0:
            raise ConfigError(f"{where}: limit_reaction_s must be >= 0")
        if s.max_value_age_s < s.period:
            raise ConfigError(f"{where}: max_value_age_s must be at least one cycle")
        return s

    @property
    def period(self) -> float:
        return 1.0 / self.cycle_hz


@dataclass(frozen=True)
class JointLimits:
    name: str
    module_id: int
    lo: float            # rad, Table 1 limit + margin
    hi: float            # rad, Table 1 limit - margin
    max_velocity: float  # rad/s
    max_acceleration: float
    max_current: float   # A
    torque_constant: float  # N·m/A
    margin: float = 0.0  # rad between lo/hi and the Table 1 limits (the modules' soft limits)

    @classmethod
    def from_joint(cls, joint, settings: Settings) -> "JointLimits":
        margin = math.radians(settings.joint_limit_margin_deg)
        return cls(joint.name, joint.module_id, joint.min + margin, joint.max - margin,
                   joint.max_velocity * settings.velocity_scale, joint.max_acceleration,
                   joint.max_current * settings.current_scale, joint.torque_constant, margin)


@dataclass(frozen=True)
class Rejection:
    reason: str
    detail: str
    first: bool          # first time this reason occurred: log it


class CommandGate:
    """Accepts or rejects ARM_COMMAND messages.

    Drake's start guard: a command before the first ARM_STATUS, or within
    `start_guard_s` of it (a controller left running from before the bridge
    started), is rejected; once tripped, the guard holds until that
    command stream has been silent for `start_guard_s` (the controller was
    restarted), so a left-over controller never takes over the arm.

    With `joints` (config/rigs), a value beyond what the joint can physically
    do (Table 1 velocity, max_current, k_t·max_current, [min, max] position)
    is rejected as `out_of_range`: it is a controller bug, not a setpoint to
    clamp. Within those, the bridge's own (scaled, margined) limits clamp.
    """

    def __init__(self, n: int, session: int, settings: Settings, joints=None):
        self.n, self.session, self.settings = n, session, settings
        self.joints = list(joints) if joints is not None else None
        self.first_status: float | None = None
        self.guard_tripped = False
        self._last_guarded = 0.0
        self.counts: Counter[str] = Counter()
        self.last_rejection: Rejection | None = None

    def status_published(self, now: float) -> None:
        if self.first_status is None:
            self.first_status = now

    def check(self, cmd, now: float, wall_us: int) -> Rejection | None:
        reason, detail = self._reason(cmd, now, wall_us)
        if reason is None:
            return None
        first = self.counts[reason] == 0
        self.counts[reason] += 1
        self.last_rejection = Rejection(reason, detail, first)
        return self.last_rejection

    def _reason(self, cmd, now: float, wall_us: int) -> tuple[str | None, str]:
        s = self.settings
        if self.first_status is None:
            return "before_first_status", f"command seq {cmd.seq} before the first ARM_STATUS"
        if self.guard_tripped:
            if now - self._last_guarded < s.start_guard_s:
                self._last_guarded = now
                return "start_guard", (f"command seq {cmd.seq}: a controller was already running "
                                       f"when the bridge started; stop it for {s.start_guard_s} s")
            self.guard_tripped = False
        elif now - self.first_status < s.start_guard_s:
            self.guard_tripped, self._last_guarded = True, now
            return "start_guard", (f"command seq {cmd.seq} {1e3 * (now - self.first_status):.0f} ms "
                                   f"after the first ARM_STATUS (guard {s.start_guard_s} s): "
                                   "controller left running")
        if cmd.session != self.session:
            return "session", f"session {cmd.session} is not this bridge's {self.session}"
        age = (wall_us - cmd.utime) * 1e-6
        if age > s.staleness_s:
            return "stale", f"utime {cmd.utime} is {age:.3f} s old (limit {s.staleness_s} s)"
        if cmd.n != self.n or len(cmd.value) != self.n:
            return "joint_count", f"{cmd.n} joints ({len(cmd.value)} values), the rig has {self.n}"
        if cmd.mode not in MODES:
            return "unknown_mode", f"mode {cmd.mode}"
        bad = [i for i, v in enumerate(cmd.value) if not math.isfinite(v)]
        if bad:
            return "not_finite", f"value[{bad[0]}] = {cmd.value[bad[0]]!r}"
        if self.joints is not None:
            for i, (v, j) in enumerate(zip(cmd.value, self.joints)):
                lo, hi, unit = physical_range(MODES[cmd.mode], j)
                slack = RANGE_TOLERANCE * max(abs(lo), abs(hi))
                if not lo - slack <= v <= hi + slack:
                    return "out_of_range", (f"value[{i}] = {v:.6g} {unit} outside {j.name}'s "
                                            f"[{lo:.6g}, {hi:.6g}] ({MODES[cmd.mode]} mode)")
        return None, ""


def physical_range(mode: str, joint) -> tuple[float, float, str]:
    """What a joint can do at all, from config/rigs (no margins, no scales)."""
    if mode == "velocity":
        return -joint.max_velocity, joint.max_velocity, "rad/s"
    if mode == "current":
        return -joint.max_current, joint.max_current, "A"
    if mode == "torque":
        t = joint.max_current * joint.torque_constant
        return -t, t, "N·m"
    return joint.min, joint.max, "rad"


@dataclass
class Plan:
    """What every module is sent this cycle."""
    kind: str                      # "velocity" (FVEL), "current" (FCUR), "ramp" (FRAMP)
    values: list[float]            # rad/s, A or rad per joint
    applied: list[float]           # in the command's units (torque mode: N·m)
    watchdog: bool = False
    message: str = ""
    clamped: list[bool] = field(default_factory=list)


class SafetyBoundary:
    """Latest accepted command → per-module setpoints within every limit.

    * no command yet, or after a reset: hold the latched position (FRAMP);
    * velocity: clip to ±max_velocity, then decelerate so that no joint passes
      its limit (minus margin): |v| ≤ √(2·f·a·d') and ≤ d'/T, where f < 1
      leaves the module's own deceleration slack and d' = d − 2T·|q̇| takes off
      the distance travelled during the loop's latency (ack and cycle);
    * current / torque (torque / k_t): clip to ±max_current. Near a limit the
      position is extrapolated over the data's age plus one cycle (the
      reaction time), p = q + q̇·(age + T); when the stopping point at the
      planned deceleration, p + q̇|q̇|/(2·f·a), carried on for a late next
      cycle (q̇·limit_reaction_s), lies beyond the margin, full current
      against the motion, and no current along it once the stopping
      point moved on by q̇·module_watchdog_s does (a bridge that stalls leaves
      the module its last current until the module's watchdog); inside the
      margin a wall that pushes back,
      −max_current·(p − hi)/margin − gain·q̇ at most (full current at the
      module's soft limit), so gravity or a controller pushing outwards cannot
      take the joint to BEYOND_SOFT; above overspeed_fraction of max_velocity
      no current along the motion, above max_velocity a braking current
      −gain·(q̇ − v_max);
    * position: the target clipped into the margin;
    * watchdog: no valid command for command_timeout_s → zero velocity
      (velocity mode); torque/current mode: the joints held (FRAMP) where the
      watchdog found them, as before the first command (zero current would let
      a gravity-loaded arm fall, or a moving joint coast on into its limit),
      no command applied; position: hold.
    """

    def __init__(self, limits: list[JointLimits], settings: Settings):
        self.limits, self.s = limits, settings
        self.hold: list[float] | None = None

    def latch(self, q: list[float]) -> None:
        self.hold = [min(max(x, lim.lo), lim.hi) if lim.lo < lim.hi else x
                     for x, lim in zip(q, self.limits)]

    def plan(self, now: float, cmd, cmd_time: float | None, q, qd, ages=None) -> Plan:
        """`ages`: how old each joint's q and q̇ are (s); None: fresh."""
        n = len(self.limits)
        if cmd is None:
            if self.hold is None:
                self.latch(list(q))
            return Plan("ramp", list(self.hold), [0.0] * n, message="holding: no command yet")
        mode = MODES[cmd.mode]
        age = now - cmd_time
        if age > self.s.command_timeout_s:
            msg = f"watchdog: no valid command for {1e3 * age:.0f} ms"
            if mode == "velocity":
                return Plan("velocity", [0.0] * n, [0.0] * n, True, msg)
            if mode in ("current", "torque"):
                # not zero current: a gravity-loaded arm would fall, or coast on into a limit
                if self.hold is None:
                    self.latch(list(q))
                return Plan("ramp", list(self.hold), [0.0] * n, True,
                            msg + "; holding the joints where it found them")
            self.latch(list(q))
            return Plan("ramp", list(self.hold), list(self.hold), True, msg)
        self.hold = None
        if mode == "velocity":
            v = self._velocity(list(cmd.value), q, qd)
            return Plan("velocity", v, v, clamped=[a != b for a, b in zip(v, cmd.value)])
        if mode == "position":
            t = [min(max(x, lim.lo), lim.hi) for x, lim in zip(cmd.value, self.limits)]
            return Plan("ramp", t, t, clamped=[a != b for a, b in zip(t, cmd.value)])
        currents = [x / lim.torque_constant if mode == "torque" else x
                    for x, lim in zip(cmd.value, self.limits)]
        i = self._current(currents, q, qd, ages or [0.0] * n)
        applied = [x * lim.torque_constant if mode == "torque" else x
                   for x, lim in zip(i, self.limits)]
        return Plan("current", i, applied, clamped=[a != b for a, b in zip(i, currents)])

    def _velocity(self, v: list[float], q, qd) -> list[float]:
        out = []
        for x, pos, vel, lim in zip(v, q, qd, self.limits):
            x = max(-lim.max_velocity, min(lim.max_velocity, x))
            lag = 2.0 * self.s.period * abs(vel)
            up, down = lim.hi - pos - lag, pos - lim.lo - lag
            x = min(x, self._stop_speed(up, lim)) if x > 0 else max(x, -self._stop_speed(down, lim))
            out.append(x)
        return out

    def _stop_speed(self, distance: float, lim: JointLimits) -> float:
        """Largest speed towards a limit `distance` away that can still stop before it."""
        if distance <= 0.0:
            return 0.0
        decel = self.s.limit_deceleration_fraction * lim.max_acceleration
        return min(math.sqrt(2.0 * decel * distance), distance / self.s.period)

    def _current(self, i: list[float], q, qd, ages) -> list[float]:
        out = []
        for x, pos, vel, age, lim in zip(i, q, qd, ages, self.limits):
            x = max(-lim.max_current, min(lim.max_current, x))
            g, imax = self.s.limit_braking_gain, lim.max_current
            p = pos + vel * (max(0.0, age) + self.s.period)
            decel = self.s.limit_deceleration_fraction * lim.max_acceleration
            stop = p + vel * abs(vel) / (2.0 * decel)
            wall = imax / lim.margin if lim.margin > 0 else 0.0
            # A module keeps applying its last current until its watchdog expires: should the
            # bridge stall now (measured on a busy machine: 45 ms without a cycle, 66 ms without
            # a reply), a push along the motion would be applied that long. No push outwards
            # when the joint, carried on for module_watchdog_s, could no longer stop in time.
            stall = vel * self.s.module_watchdog_s
            if vel > 0 and stop + stall > lim.hi:
                x = min(x, 0.0)
            elif vel < 0 and stop + stall < lim.lo:
                x = max(x, 0.0)
            late = vel * self.s.limit_reaction_s
            if vel > 0 and stop + late > lim.hi:
                x = -imax                      # brake now, or it will not stop inside the margin
            elif vel < 0 and stop + late < lim.lo:
                x = imax
            if p > lim.hi:
                x = min(x, -wall * (p - lim.hi) - g * vel)
            elif p < lim.lo:
                x = max(x, -wall * (p - lim.lo) - g * vel)
            # Table 1 velocity limits hold in current mode too: no current along
            # the motion near the limit, braking current beyond it.
            if abs(vel) > self.s.overspeed_fraction * lim.max_velocity and x * vel > 0:
                x = 0.0
            if abs(vel) > lim.max_velocity:
                x = -g * (vel - math.copysign(lim.max_velocity, vel))
            out.append(max(-lim.max_current, min(lim.max_current, x)))
        return out
