"""A joint driven into its limit in torque mode, with one core kept busy: the
bridge's limits act before the module's. vertical2's joint 2 is pushed
outwards with a constant torque (plus gravity) until it reaches its limit and
beyond the time it needs to stop; the bridge brakes it from extrapolated data
(age + one cycle, + limit_reaction_s for a late next cycle) and holds it
with its wall inside joint_limit_margin_deg, so no module ever reports BEYOND_SOFT and the bridge never faults.
0.8 s in, the commands stop for 1 s while joint 1 (no torque) swings: the bridge's watchdog holds
both joints where it found them (a bare zero current let joint 1 drag joint 2 on past its limit)."""
import math
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

import rig
from powercube import codec as c
from rig_processes import Bus, started, wait_accepting
from rigcommon.config import load_rig, process_config

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
from busy_core import one_core_busy  # noqa: E402

S = rig.joint_status_t


def publish_torque(bus: Bus, torque, seq):
    status = bus.latest["ARM_STATUS"]
    cmd = rig.joint_command_t()
    cmd.utime, cmd.seq, cmd.session, cmd.features_seq = int(time.time() * 1e6), seq, status.session, -1
    cmd.mode, cmd.n, cmd.value = rig.joint_command_t.TORQUE, len(torque), [float(v) for v in torque]
    bus.lc.publish("ARM_COMMAND", cmd.encode())


def test_torque_mode_stops_inside_the_margin_under_load(tmp_path, fault_row):
    cfg = load_rig("vertical2")
    joint = cfg.joints[1]
    bridge = process_config("bridge", "vertical2")
    margin = math.radians(bridge["joint_limit_margin_deg"])
    push = -2.0          # N·m outwards on joint 2 (towards min_deg), 40 % of k_t·max_current, gravity on top
    # 1 s without commands, 0.8 s into the push, while joint 1 (no torque) swings and drags joint 2 on
    # outwards: with a watchdog that sent a bare zero current joint 2 crossed its soft limit in 3 of 3
    # runs (0.01-0.03° past it, 2026-12-24; 2 of 3 at 0.6 s or 1.0 s), as in a CI run whose
    # publisher was off the CPU for 400 ms 1.0 s into the push
    silent_at, silence = 0.8, 1.0
    bus = Bus(keep=("ARM_STATUS",))
    # One core kept busy, ended by PID on exit; not a second one when a busy CI rehearsal already has it.
    with one_core_busy(seconds=60) as (busy_before, added), \
            started(["sim_arm", "arm_bridge"], "vertical2", tmp_path, bus):
        wait_accepting(bus)
        seq, end = 0, time.monotonic() + silent_at
        while time.monotonic() < end:
            publish_torque(bus, [0.0, push], seq)
            seq += 1
            bus.spin(0.01)
        silent_from, last_before = time.time() * 1e6, seq - 1
        silent_us = (silent_from, silent_from + silence * 1e6)
        bus.spin(silence)
        end = time.monotonic() + 4.0 - silent_at
        while time.monotonic() < end:
            publish_torque(bus, [0.0, push], seq)
            seq += 1
            bus.spin(0.01)
    statuses = [s for s in bus.kept["ARM_STATUS"] if s.command_mode == rig.joint_command_t.TORQUE]
    q2 = np.array([s.position[1] for s in statuses])
    pushed = np.array([not silent_us[0] <= s.utime < silent_us[1] for s in statuses])
    words = [s.module_state[1] for s in statuses]
    beyond = sum(1 for w in words if w & c.ST_BEYOND_SOFT)
    faults = sum(1 for s in statuses if s.bridge_state == S.FAULT)
    # The silence as the bridge saw it: its statuses from the silence's start whose last command is
    # one from before it, from its first WATCHDOG on (its timeout counts from when a command arrived,
    # which the command's utime does not tell on a busy core). Each says WATCHDOG, or STALE where a
    # late cycle or an old reply overrides it (vertical2's bound is 3 ms: with the host taking vCPUs,
    # a CI run had only 311 WATCHDOG statuses in this second); none may say OK.
    held = [s for s in statuses if s.utime >= silent_us[0] and s.last_command_seq <= last_before]
    first = next((k for k, s in enumerate(held) if s.bridge_state == S.WATCHDOG), len(held))
    unfed = held[first:]
    in_state = Counter(s.bridge_state for s in unfed)
    watchdog, stale, missed = (in_state[k] for k in (S.WATCHDOG, S.STALE, S.OK))
    unfed_s = (unfed[-1].utime - unfed[0].utime) / 1e6 if unfed else 0.0
    lowest = float(q2.min()) if q2.size else float("nan")
    inside = lowest - joint.min                      # > 0: the soft limit was never reached
    # while pushed it did get to the limit's margin band: the bridge holds it just outside the band's
    # edge, so within 1° of it counts (measured: 0.62-0.77° outside it with limit_reaction_s 0.03, in
    # 8 runs, 2026-12-24; 0.12-0.19° with 0, which let one CI run through the whole band)
    reached_margin = bool(pushed.any()) and float(q2[pushed].min()) < joint.min + margin + math.radians(1.0)
    # the silence is 10 command timeouts (100 ms each): the bridge's watchdog held for most of it
    # (0.9 s), measured in the statuses' own time, not their number, which a receive buffer
    # overflowing in this busy test process would cut
    went_silent = unfed_s > 0.5 * silence and watchdog > 0 and missed == 0
    ok = bool(q2.size) and beyond == 0 and faults == 0 and inside > 0 and reached_margin and went_silent
    fault_row("torque mode driven into a joint limit, one core busy",
              f"vertical2 joint 2 pushed outwards at {-push} N·m (plus gravity) for 4 s, with {silence:g} s "
              f"without commands {silent_at:g} s in (the bridge's watchdog; joint 1 swinging), one core busy "
              f"({'a Python busy loop' if added else 'already'}: {busy_before:.1f} CPUs busy before)",
              "the bridge brakes from extrapolated data and holds the joint inside its margin; "
              "its watchdog holds the joints where it found them: no BEYOND_SOFT, no FAULT",
              f"closest {math.degrees(inside):.2f}° to the soft limit (margin "
              f"{math.degrees(margin):.0f}°); BEYOND_SOFT in {beyond} statuses; FAULT in {faults}; "
              f"without commands for {unfed_s:.2f} s: WATCHDOG in {watchdog} statuses, STALE in {stale}, "
              f"OK in {missed}", ok)
    assert q2.size > 100
    assert reached_margin, f"joint 2 got only to {math.degrees(float(q2[pushed].min())):.1f}° while pushed"
    assert went_silent, f"{unfed_s:.2f} s without commands: WATCHDOG {watchdog}, STALE {stale}, OK {missed}"
    assert beyond == 0 and faults == 0 and inside > 0, (math.degrees(inside), beyond, faults)
