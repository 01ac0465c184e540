"""The I/O-free safety core: every acceptance rule and every clamp."""
import math

import pytest

import rig
from arm_bridge.safety import CommandGate, JointLimits, SafetyBoundary, Settings
from rigcommon.config import ConfigError, load_rig, process_config

V, T, CUR, POS = (rig.joint_command_t.VELOCITY, rig.joint_command_t.TORQUE,
                  rig.joint_command_t.CURRENT, rig.joint_command_t.POSITION)
SESSION = 1234567
WALL = 1_800_000_000_000_000


def cmd(values, mode=V, session=SESSION, utime=WALL, seq=1):
    m = rig.joint_command_t()
    m.utime, m.seq, m.session, m.mode = utime, seq, session, mode
    m.value = list(values)
    m.n = len(m.value)
    return m


def settings(**kw):
    return Settings(start_guard_s=0.25, staleness_s=0.5, command_timeout_s=0.1, cycle_hz=100, **kw)


def open_gate(n=2):
    g = CommandGate(n, SESSION, settings())
    g.status_published(10.0)
    return g


def test_settings_from_both_rig_sections():
    for name in ("powercube7", "vertical2"):
        s = Settings.from_config(process_config("bridge", name))
        assert s.command_timeout_s == 0.1 and s.period <= 0.5 * s.module_watchdog_s
    with pytest.raises(ConfigError, match="unknown keys"):
        Settings.from_config({"cycle_hz": 10, "typo": 1})
    # the cycle refreshes the module watchdog: at most half of it
    with pytest.raises(ConfigError, match="at most half of module_watchdog_s"):
        Settings.from_config({"cycle_hz": 20, "module_watchdog_s": 0.06})
    Settings.from_config({"cycle_hz": 34, "module_watchdog_s": 0.06, "max_value_age_s": 0.05})
    with pytest.raises(ConfigError, match="limit_reaction_s must be >= 0"):
        Settings.from_config({"limit_reaction_s": -0.01})
    with pytest.raises(ConfigError, match="ack_wait_fraction"):
        Settings.from_config({"ack_wait_fraction": 1.0})
    with pytest.raises(ConfigError, match="max_value_age_s"):
        Settings.from_config({"cycle_hz": 100, "max_value_age_s": 0.005})


def test_valid_command_accepted():
    assert open_gate().check(cmd([0.1, 0.2]), 11.0, WALL) is None


@pytest.mark.parametrize("message, reason", [
    (cmd([0.1, 0.2], session=SESSION + 1), "session"),
    (cmd([0.1, 0.2], utime=WALL - 600_000), "stale"),
    (cmd([0.1, 0.2, 0.3]), "joint_count"),
    (cmd([0.1, 0.2], mode=0), "unknown_mode"),
    (cmd([0.1, 0.2], mode=5), "unknown_mode"),
    (cmd([0.1, math.nan]), "not_finite"),
    (cmd([-math.inf, 0.0], mode=T), "not_finite"),
])
def test_rejections(message, reason):
    g = open_gate()
    r = g.check(message, 11.0, WALL)
    assert r.reason == reason and r.first
    assert g.check(message, 11.0, WALL).first is False
    assert g.counts[reason] == 2


def test_values_beyond_the_joints_physical_range_rejected():
    rig_cfg = load_rig("vertical2")
    g = CommandGate(2, SESSION, settings(), joints=rig_cfg.joints)
    g.status_published(10.0)
    j = rig_cfg.joints[0]
    t_max = j.max_current * j.torque_constant
    for values, mode in (([j.max_velocity * 1.01, 0.0], V), ([0.0, -1e6], CUR),
                         ([t_max * 1.5, 0.0], T), ([j.max + 0.01, 0.0], POS)):
        r = g.check(cmd(values, mode=mode), 11.0, WALL)
        assert r is not None and r.reason == "out_of_range", (values, mode)
    assert g.counts["out_of_range"] == 4
    j2 = rig_cfg.joints[1]
    for values, mode in (([j.max_velocity, -j2.max_velocity], V),
                         ([t_max, -j2.max_current * j2.torque_constant], T), ([j.min, j2.max], POS)):
        assert g.check(cmd(values, mode=mode), 11.0, WALL) is None, (values, mode)


def test_joint_count_field_must_match_values():
    m = cmd([0.1, 0.2])
    m.n = 3   # encode() would refuse; a decoded foreign message could disagree
    assert open_gate().check(m, 11.0, WALL).reason == "joint_count"


def test_before_first_status_rejected():
    g = CommandGate(2, SESSION, settings())
    assert g.check(cmd([0, 0]), 1.0, WALL).reason == "before_first_status"


def test_start_guard_latches_until_the_stream_pauses():
    g = open_gate()
    t = 10.1
    assert g.check(cmd([0, 0]), t, WALL).reason == "start_guard"
    for _ in range(100):        # a left-over controller streaming at 100 Hz: never accepted
        t += 0.01
        assert g.check(cmd([0, 0]), t, WALL).reason == "start_guard"
    t += 0.3                    # restarted: silent for longer than the guard
    assert g.check(cmd([0, 0]), t, WALL) is None
    fresh = open_gate()         # a controller that starts after the guard is fine
    assert fresh.check(cmd([0, 0]), 10.3, WALL) is None


def limits(n=2, **kw):
    base = dict(name="j", module_id=1, lo=-1.0, hi=1.0, max_velocity=2.0,
                max_acceleration=8.0, max_current=4.0, torque_constant=0.5)
    base.update(kw)
    return [JointLimits(**{**base, "module_id": k + 1}) for k in range(n)]


def test_hold_latched_before_first_command():
    b = SafetyBoundary(limits(), settings())
    p = b.plan(0.0, None, None, [0.3, -0.2], [0, 0])
    assert (p.kind, p.values) == ("ramp", [0.3, -0.2])
    p = b.plan(0.5, None, None, [0.35, -0.1], [0, 0])   # drifted: still the latched pose
    assert p.values == [0.3, -0.2]


def test_velocity_clamped_to_limit():
    b = SafetyBoundary(limits(), settings())
    p = b.plan(0.0, cmd([5.0, -5.0]), 0.0, [0.0, 0.0], [0, 0])
    assert p.kind == "velocity" and p.values == [2.0, -2.0] and p.clamped == [True, True]


def test_velocity_decelerates_towards_joint_limit():
    b = SafetyBoundary(limits(), settings())
    p = b.plan(0.0, cmd([2.0, -2.0]), 0.0, [0.9, -0.9995], [0, 0])
    assert p.values[0] == pytest.approx(math.sqrt(2 * 0.5 * 8.0 * 0.1))
    assert p.values[1] == pytest.approx(-0.0005 / 0.01)          # d / T bound
    p = b.plan(0.0, cmd([1.0, 1.0]), 0.0, [1.0, 1.2], [0, 0])     # at / beyond the limit
    assert p.values == [0.0, 0.0]
    p = b.plan(0.0, cmd([-1.0, -1.0]), 0.0, [1.0, 1.2], [0, 0])   # back inside is allowed
    assert p.values == [-1.0, -1.0]
    p = b.plan(0.0, cmd([2.0, 2.0]), 0.0, [0.9, 0.9], [0.0, 1.0])  # latency: 2T·|q̇| off d
    assert p.values[1] == pytest.approx(math.sqrt(2 * 0.5 * 8.0 * (0.1 - 0.02)))


def test_current_clamped_torque_converted_and_braked_beyond_margin():
    b = SafetyBoundary(limits(), settings())
    p = b.plan(0.0, cmd([1.0, 9.0], mode=T), 0.0, [0, 0], [0, 0])
    assert p.kind == "current" and p.values == [2.0, 4.0] and p.applied == [1.0, 2.0]
    p = b.plan(0.0, cmd([1.0, 1.0], mode=CUR), 0.0, [1.1, 1.1], [0.0, 0.4])
    assert p.values == [0.0, -4.0]          # at rest: no outward push; moving out: full braking
    p = b.plan(0.0, cmd([-1.0, 1.0], mode=CUR), 0.0, [-1.1, 0.0], [0.0, 0.0])
    assert p.values == [0.0, 1.0]


def test_current_mode_brakes_before_the_margin_from_extrapolated_data():
    """Stopping point p + q̇|q̇|/(2·f·a) with p = q + q̇·(age + T): full current
    against the motion once it lies beyond the margin, earlier for older data."""
    b = SafetyBoundary(limits(margin=0.1), settings())      # decel f·a = 0.5 · 8 = 4 rad/s²
    # 1.5 rad/s towards hi = 1 stops 1.5²/8 = 0.28 rad later (+ 0.015 in one cycle): brake beyond q = 0.705
    p = b.plan(0.0, cmd([1.0, 1.0], mode=CUR), 0.0, [0.6, 0.72], [1.5, 1.5])
    assert p.values == [1.0, -4.0]
    # at q = 0.67 fresh data need no braking yet; 30 ms old data are 0.045 rad behind: brake
    p = b.plan(0.0, cmd([1.0, 1.0], mode=CUR), 0.0, [0.67, 0.67], [1.5, 1.5], ages=[0.0, 0.03])
    assert p.values[1] == -4.0
    # ... but no push along the motion: carried on for the module's watchdog (60 ms, 0.09 rad),
    # its stop would lie at 1.056 > 1; at q = 0.6 (stop 0.985 even then) the push is passed
    assert p.values[0] == 0.0
    p = b.plan(0.0, cmd([1.0, -1.0], mode=CUR), 0.0, [0.6, 0.67], [1.5, 1.5])
    assert p.values == [1.0, -1.0]                 # a current against the motion is always passed
    p = b.plan(0.0, cmd([-1.0, 1.0], mode=CUR), 0.0, [-0.67, -0.6], [-1.5, -1.5])
    assert p.values == [0.0, 1.0]                  # the same at the lower limit
    # moving away from a limit is never braked
    p = b.plan(0.0, cmd([-1.0, 1.0], mode=CUR), 0.0, [0.9, -0.9], [-1.5, 1.5])
    assert p.values == [-1.0, 1.0]


def test_current_mode_brakes_earlier_by_the_reaction_allowance():
    """limit_reaction_s: the stopping point as if the joint carried on that long before the next
    cycle, so a late cycle still stops it inside the margin."""
    b = SafetyBoundary(limits(margin=0.1), settings(limit_reaction_s=0.03))
    # 1.5 rad/s towards hi = 1: stop at q + 0.015 + 0.28; 30 ms later 0.045 rad further: brake beyond q = 0.66
    p = b.plan(0.0, cmd([1.0, 1.0], mode=CUR), 0.0, [0.65, 0.67], [1.5, 1.5])
    assert p.values == [0.0, -4.0]      # 0.65: no push (the watchdog rule) but no brake yet
    p = b.plan(0.0, cmd([-1.0, -1.0], mode=CUR), 0.0, [-0.65, -0.67], [-1.5, -1.5])
    assert p.values == [0.0, 4.0]
    # at rest the allowance is nothing: the wall inside the margin is the same
    p = b.plan(0.0, cmd([4.0, 4.0], mode=CUR), 0.0, [1.05, 0.0], [0.0, 0.0])
    assert p.values == [pytest.approx(-2.0), 4.0]


def test_current_mode_wall_inside_the_margin_holds_against_a_push():
    """Inside the margin the bridge pushes back, up to full current at the
    module's soft limit, so an outward command (or gravity) cannot reach it."""
    b = SafetyBoundary(limits(margin=0.1), settings())
    p = b.plan(0.0, cmd([4.0, -4.0], mode=CUR), 0.0, [1.05, -1.05], [0.0, 0.0])
    assert p.values == [pytest.approx(-2.0), pytest.approx(2.0)]       # half way: half the current
    p = b.plan(0.0, cmd([4.0, 4.0], mode=CUR), 0.0, [1.099, 0.0], [0.0, 0.0])
    assert p.values[0] == pytest.approx(-4.0 * 0.99, rel=1e-6) and p.values[1] == 4.0


def test_current_mode_keeps_the_velocity_limit():
    b = SafetyBoundary(limits(), settings())
    # max_velocity 2: at 1.5 rad/s a push along the motion is fine, at 1.8 it is cut,
    # a push against it stays; beyond 2 rad/s a braking current comes back.
    p = b.plan(0.0, cmd([1.0, 1.0], mode=CUR), 0.0, [0, 0], [1.5, 1.8])
    assert p.values == [1.0, 0.0]
    p = b.plan(0.0, cmd([-1.0, 1.0], mode=CUR), 0.0, [0, 0], [1.8, -2.4])
    assert p.values == [-1.0, pytest.approx(5.0 * 0.4)]


def test_position_targets_clipped():
    b = SafetyBoundary(limits(), settings())
    p = b.plan(0.0, cmd([3.0, -0.5], mode=POS), 0.0, [0, 0], [0, 0])
    assert (p.kind, p.values) == ("ramp", [1.0, -0.5])


def test_watchdog_zero_velocity_hold_position():
    b = SafetyBoundary(limits(), settings())
    assert not b.plan(0.099, cmd([1.0, 1.0]), 0.0, [0, 0], [0, 0]).watchdog
    p = b.plan(0.11, cmd([1.0, 1.0]), 0.0, [0, 0], [0, 0])
    assert p.watchdog and (p.kind, p.values) == ("velocity", [0.0, 0.0]) and "watchdog" in p.message
    p = b.plan(0.11, cmd([1.0, 1.0], mode=T), 0.0, [0, 0], [0, 0])
    assert p.watchdog and (p.kind, p.values, p.applied) == ("ramp", [0.0, 0.0], [0.0, 0.0])
    p = b.plan(0.11, cmd([0.5, 0.5], mode=POS), 0.0, [0.2, 0.1], [0, 0])
    assert p.watchdog and (p.kind, p.values) == ("ramp", [0.2, 0.1])


def test_watchdog_in_torque_mode_holds_the_joints_where_it_found_them():
    """A controller that falls silent in torque mode: the joints held (FRAMP) at the positions of
    the watchdog's first cycle, no command applied. A CI run saw the watchdog's zero current let
    vertical2's joint 2, dragged on by joint 1, go through its whole margin to 0.01° past the soft
    limit, its test's publisher off the CPU for 400 ms."""
    b = SafetyBoundary(limits(margin=0.1), settings())
    p = b.plan(0.11, cmd([-1.0, 1.0], mode=T), 0.0, [-0.72, 0.5], [-1.5, 0.0])
    assert p.watchdog and "watchdog" in p.message and "holding" in p.message
    assert (p.kind, p.values, p.applied) == ("ramp", [-0.72, 0.5], [0.0, 0.0])
    p = b.plan(0.12, cmd([-1.0, 1.0], mode=T), 0.0, [-0.8, 0.6], [-1.5, 0.0])
    assert (p.kind, p.values) == ("ramp", [-0.72, 0.5])      # where it found them, not where they are
    p = b.plan(0.2, cmd([1.0, 1.0], mode=CUR), 0.15, [-0.8, 0.6], [0.0, 0.0])
    assert not p.watchdog and p.kind == "current"           # the next valid command takes over again
    p = b.plan(0.3, cmd([1.0, 1.0], mode=CUR), 0.15, [-1.2, 0.6], [0.0, 0.0])
    assert p.watchdog and p.values == [-1.0, 0.6]           # a new hold, clipped into the limits


def test_limits_from_config_apply_margin_and_scale():
    r = load_rig("powercube7")
    s = Settings(joint_limit_margin_deg=2.0, velocity_scale=0.5)
    lim = JointLimits.from_joint(r.joints[0], s)
    assert lim.hi == pytest.approx(math.radians(158)) and lim.lo == pytest.approx(math.radians(-158))
    assert lim.max_velocity == pytest.approx(2.618 / 2)
