"""ARM_COMMANDs the bridge must refuse, end to end through the running
arm_bridge + sim_arm (powercube7): NaN, inf, beyond the joints' physical
range, wrong joint count, unknown mode, stale utime, a foreign session,
and real commands of an earlier bridge run replayed from its log. Every one
must be rejected and counted under its reason in PROCESS_STATUS, no command
accepted (ARM_STATUS.last_command_seq), and the arm must not move."""
from __future__ import annotations

import math
import subprocess
import time

import lcm
import pytest

import rig
from rigcommon.config import REPO_ROOT
from rigtools.orchestration.procs import ManagedProcess

S = rig.joint_status_t
V, T = rig.joint_command_t.VELOCITY, rig.joint_command_t.TORQUE
N_EACH = 200
STILL_RAD = 1e-4          # the arm "does not move": every joint within this of where it was
RIG = str(REPO_ROOT / ".venv" / "bin" / "rig")


def command(session, seq, values, mode=V, utime=None):
    m = rig.joint_command_t()
    m.utime, m.seq, m.session, m.features_seq, m.mode = utime or int(time.time() * 1e6), seq, session, -1, mode
    m.value, m.n = list(values), len(values)
    return m


def zeros(n=7, **at):
    v = [0.0] * n
    for k, x in at.items():
        v[int(k[1:])] = x
    return v


# case -> (reason, what is wrong, how to build the k-th command from (session, seq))
CASES = {
    "NaN velocity": ("not_finite", "joint 1 velocity NaN", lambda s, q: command(s, q, zeros(j0=math.nan))),
    "inf velocity / -inf torque": ("not_finite", "joint 2 +inf rad/s or -inf N·m, alternating", lambda s, q: command(
        s, q, zeros(j1=math.inf) if q % 2 else zeros(j1=-math.inf), mode=V if q % 2 else T)),
    "out of range (10x Table 1 velocity, 1e4 N·m)": (
        "out_of_range", "joint 1 at 26.18 rad/s (Table 1: 2.618) or joint 3 at 1e4 N·m, alternating",
        lambda s, q: command(s, q, zeros(j0=26.18) if q % 2 else zeros(j2=1e4), mode=V if q % 2 else T)),
    "wrong length (6 of 7 joints)": ("joint_count", "6 values for the 7-joint arm",
                                     lambda s, q: command(s, q, [0.1] * 6)),
    "unknown mode 9": ("unknown_mode", "mode 9 (VELOCITY..POSITION are 1..4)",
                       lambda s, q: command(s, q, zeros(j0=0.1), mode=9)),
    "stale utime (2 s old)": ("stale", "utime 2 s in the past (staleness_s 0.5)", lambda s, q: command(
        s, q, zeros(j0=0.1), utime=int((time.time() - 2.0) * 1e6))),
    "foreign session id": ("session", "another session id than the bridge's",
                           lambda s, q: command(s ^ 0x5A5A, q, zeros(j0=0.1))),
}


class Watch:
    """Largest joint excursion (SIM_TRUTH) and any accepted command (ARM_STATUS) while watching."""

    def __init__(self, mon):
        self.mon, self.q0 = mon, list(mon.latest["SIM_TRUTH"].position)
        self.excursion, self.accepted = 0.0, set()
        self.seq0 = mon.latest["ARM_STATUS"].last_command_seq
        mon.watchers.append(self)

    def __call__(self, ch, m):
        if ch == "SIM_TRUTH":
            self.excursion = max(self.excursion, max(abs(a - b) for a, b in zip(m.position, self.q0)))
        elif ch == "ARM_STATUS" and m.last_command_seq != self.seq0:
            self.accepted.add(m.last_command_seq)

    def done(self):
        self.mon.watchers.remove(self)


def still(mon, seconds=0.3):
    """Wait until the arm has been at rest for a moment (earlier tests may have moved it)."""
    def at_rest():
        s = mon.latest["ARM_STATUS"]
        return max(abs(v) for v in s.velocity) < 1e-3
    assert mon.spin(10, until=at_rest)
    mon.spin(seconds)


def rejected(mon, reason):
    return mon.counters("arm_bridge").get(f"rejected_{reason}", 0)


@pytest.mark.parametrize("case", list(CASES))
def test_bad_commands_rejected(case, arm_rig, fault_row):
    mon = arm_rig.mon
    reason, what, build = CASES[case]
    still(mon)
    mon.fresh_status("arm_bridge")
    base = rejected(mon, reason)
    watch = Watch(mon)
    try:
        for k in range(N_EACH):
            mon.publish("ARM_COMMAND", build(arm_rig.session, 30_000_000 + k))
            mon.spin(0.005)
        mon.fresh_status("arm_bridge", required=False)
    finally:
        watch.done()
    counted = rejected(mon, reason) - base
    alive = arm_rig.alive()
    ok = counted == N_EACH and not watch.accepted and watch.excursion < STILL_RAD and alive
    fault_row(f"bad command: {case}", f"{N_EACH} ARM_COMMANDs at 200 Hz: {what}",
              f"all rejected as {reason} (PROCESS_STATUS rejected_{reason}); none accepted; the arm held still"
              if ok else f"{'' if alive else 'a process DIED; '}counted {counted}, accepted "
                         f"{sorted(watch.accepted)[:3]}, moved {watch.excursion:.2e} rad",
              f"{N_EACH} sent, {counted} counted as {reason}, {len(watch.accepted)} accepted, "
              f"largest joint excursion {watch.excursion:.1e} rad", ok)
    assert alive and counted == N_EACH
    assert not watch.accepted
    assert watch.excursion < STILL_RAD


def test_replayed_commands_of_an_earlier_bridge_run_rejected(arm_rig, fault_row, tmp_path):
    mon = arm_rig.mon
    log = tmp_path / "old-session.lcmlog"
    # 1. real commands of this bridge session, recorded by the rig's logger, accepted (the arm moves)
    logger = ManagedProcess("logger", [RIG, "log", "-c", "ARM_COMMAND", "-o", str(log), "--lcm-url", mon.url],
                            tmp_path / "logger.log")
    logger.start()
    try:
        assert mon.spin(30, until=lambda: mon.running.get("logger") == logger.pid), logger.tail()
        old_session = arm_rig.session
        for k in range(100):
            mon.publish("ARM_COMMAND", command(old_session, 40_000_000 + k,
                                               zeros(j0=0.2 * math.sin(2 * math.pi * k / 100))))
            mon.spin(0.02)
        accepted_then = mon.latest["ARM_STATUS"].last_command_seq
    finally:
        logger.stop()
    recorded = sum(1 for e in lcm.EventLog(str(log), "r") if e.channel == "ARM_COMMAND")
    assert accepted_then >= 40_000_000 + 90, "the recorded commands were not accepted in their own session"
    # 2. a new bridge run (new session), then the old log replayed onto the bus
    arm_rig.restart_bridge()
    assert arm_rig.session != old_session
    still(mon)
    mon.fresh_status("arm_bridge")
    base = rejected(mon, "session")
    watch = Watch(mon)
    try:
        out = subprocess.run([RIG, "replay", str(log), "-c", "ARM_COMMAND", "--allow-commands", "--lcm-url", mon.url],
                             capture_output=True, text=True, timeout=60)
        mon.fresh_status("arm_bridge", required=False)
    finally:
        watch.done()
    counted = rejected(mon, "session") - base
    ok = (out.returncode == 0 and counted == recorded and recorded >= 90 and not watch.accepted
          and watch.excursion < STILL_RAD)
    fault_row("bad command: replayed from an earlier bridge run's log",
              f"{recorded} ARM_COMMANDs recorded by `rig log` in session {old_session:x} (accepted then), "
              "bridge restarted, log played back with `rig replay --allow-commands`",
              "all rejected as session (not this bridge run's); none accepted; the arm held still" if ok else
              f"replay exit {out.returncode}, accepted {sorted(watch.accepted)[:3]}, moved {watch.excursion:.2e}",
              f"{recorded} replayed, {counted} counted as session, {len(watch.accepted)} accepted, "
              f"largest joint excursion {watch.excursion:.1e} rad", ok)
    assert out.returncode == 0, out.stderr[-2000:]
    assert recorded >= 90 and counted == recorded
    assert not watch.accepted and watch.excursion < STILL_RAD
