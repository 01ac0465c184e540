"""Malformed CAN frames on the python-can bus of a running arm_bridge +
sim_arm (powercube7): 100,000 frames of wrong DLC, unknown command, wrong
echo, wrong module id and garbage ids, for the bridge (reply ids) and for
the emulated modules (host ids), paced at a rate the bus could carry. Both
must count every frame they read in its class (PROCESS_STATUS), nothing
may crash or fault, and the arm must move on command afterwards.

The flood lasts 20 s. On a VM whose host takes a vCPU for 80 ms or more
(a CI run on 2026-12-25 saw 1164 stalls of 50-190 ms in 12 min), the bridge
goes silent that long now and then and the modules' 80 ms watchdog trips, as
real modules' would: a FAULT that has nothing to do with the frames. The
test resets such a FAULT at once, as an operator would, so the rest of the
flood still meets a running bridge, and at the end accepts it only where the
session's stall watch saw the machine stop a vCPU just before it; any other
FAULT stands."""
from __future__ import annotations

import math
import os
import random
import struct
import time
from collections import Counter

import rig
from powercube import codec as c
from powercube import ids
from powercube.canbus import bus_settings, open_bus
from rigcommon.config import load_rig

from .udp import deaf, receive_buffer_errors

N = int(os.environ.get("RIG_FAULTS_CAN_N", "100000"))
RATE = 5000                       # frames/s injected (a 1 Mbit/s bus carries ~7400 8-byte frames/s)
# A FAULT the machine caused: a stall seen within this long before the bridge published it
# (the modules' watchdog, 80 ms; the bridge's next cycle, 10 ms; the stall watch looks every
# 100 ms and only after the stall has ended).
EXPLAINED_WITHIN_S = 0.3
S = rig.joint_status_t
CATEGORIES = ("wrong DLC", "unknown command", "wrong echo", "wrong module id", "garbage id")
OURS = [j.module_id for j in load_rig("powercube7").joints]
OTHERS = [m for m in ids.MODULE_IDS if m not in OURS]
# Replies the bridge never asks for while running (no startup parameter either): wrong echoes.
UNASKED = ([bytes([c.CMD_GET_PARAM, p]) for p in (c.P_POSITION, c.P_TARGET_POS, c.P_RAMP_VEL,
                                                  c.P_RAMP_ACC, c.P_GEAR_RATIO)]             # + f32
           + [bytes([c.CMD_GET_PARAM, p]) for p in (c.P_SETUP, c.P_DIO, c.P_CONFIG)])       # + u32
# Replies the bridge does ask for, well-formed: their echo with another DLC is a wrong DLC.
WELL_FORMED = [c.ack_get(1, c.P_STATE, 0), c.ack_get(1, c.P_VELOCITY, 0.0), c.ack_get(1, c.P_CURRENT, 0.0),
               c.ack_get(1, c.P_POS_STATE_DIO, (0.0, 0, 0)), c.ack_motion(1, c.FVEL_EXT, 0.0),
               c.ack_motion(1, c.FRAMP_EXT, 0.0), c.ack_motion(1, c.FCUR_EXT, 0.0), c.ack_set(1, c.P_MIN_POS)]
# Bytes that are no command, parameter or motion of the subset (0x03, 0x0C: libm5api / RobWork only).
UNKNOWN_REPLY_COMMANDS = (0x03, 0x05, 0x0C, 0x44, 0x55, 0xFF)
UNKNOWN_REQUEST_COMMANDS = (0x03, 0x05, 0x0C, 0x55)
UNKNOWN_BROADCAST, UNKNOWN_PARAM, UNKNOWN_MOTION = 0x44, 0x99, 0x33
assert not set(UNKNOWN_REPLY_COMMANDS + UNKNOWN_REQUEST_COMMANDS) & set(c.COMMAND_NAMES)
assert UNKNOWN_PARAM not in c.PARAMS and UNKNOWN_MOTION not in c.MOTION_KIND


def f32(rng) -> bytes:
    return struct.pack("<f", rng.uniform(-3, 3))


def reply_frames(rng, category: str) -> c.Frame:
    """A frame on a reply id: for the bridge."""
    mid = rng.choice(OURS)
    if category == "wrong DLC":
        echo, size = rng.choice([(f.data[:2], f.dlc) for f in WELL_FORMED])
        dlc = rng.choice([n for n in range(len(echo), c.MAX_DLC + 1) if n != size])
        data = echo + rng.randbytes(dlc - len(echo))
    elif category == "unknown command":
        data = rng.choice([bytes([rng.choice(UNKNOWN_REPLY_COMMANDS)]) + rng.randbytes(rng.randint(1, 7)),
                           bytes([c.CMD_GET_PARAM, UNKNOWN_PARAM]) + rng.randbytes(4),
                           bytes([c.CMD_SET_MOTION, UNKNOWN_MOTION]) + rng.randbytes(6)])
    elif category == "wrong echo":
        data = rng.choice([rng.choice(UNASKED[:5]) + f32(rng), rng.choice(UNASKED[5:]) + rng.randbytes(4),
                           bytes([c.CMD_SET_PARAM, rng.choice(list(c.PARAMS))]),
                           bytes([c.CMD_SET_MOTION, rng.choice([c.FRAMP, c.FSTEP, c.FVEL, c.FCUR]),
                                  c.SIMPLE_MOTION_ACK_TAIL]),
                           bytes([c.CMD_SET_MOTION, c.FSTEP_EXT]) + f32(rng) + b"\x00\x00"])
    else:  # wrong module id: a well-formed reply from a module that is not ours
        mid = rng.choice(OTHERS)
        data = c.ack_get(mid, c.P_STATE, c.ST_HOME_OK).data
    return c.Frame(ids.reply_id(mid), data)


def host_frames(rng, category: str) -> c.Frame:
    """A frame on a host→module id: for the emulated modules."""
    mid = rng.choice(OURS)
    if category == "wrong DLC":
        return rng.choice([c.Frame(ids.get_id(mid), bytes([c.CMD_GET_PARAM, c.P_STATE]) + rng.randbytes(rng.randint(1, 6))),
                           c.Frame(ids.set_id(mid), bytes([c.CMD_SET_MOTION, c.FVEL_EXT]) + rng.randbytes(rng.choice([0, 1, 2, 3, 5, 6]))),
                           c.Frame(ids.ID_ALL, bytes([c.CMD_WATCHDOG, 0]) + rng.randbytes(rng.randint(1, 6)))])
    if category == "unknown command":
        nan = struct.pack("<f", math.nan)
        return rng.choice([c.Frame(ids.set_id(mid), bytes([rng.choice(UNKNOWN_REQUEST_COMMANDS)]) + rng.randbytes(3)),
                           c.Frame(ids.get_id(mid), bytes([c.CMD_GET_PARAM, UNKNOWN_PARAM])),
                           c.Frame(ids.ID_ALL, bytes([UNKNOWN_BROADCAST])),
                           c.Frame(ids.set_id(mid), bytes([c.CMD_SET_MOTION, c.FVEL_EXT]) + nan)])
    # wrong module id: a well-formed request to a module that is not on the bus
    return c.get_param(rng.choice(OTHERS), c.P_STATE)


def garbage(rng) -> c.Frame:
    while True:
        fid = rng.randrange(len(ids.STANDARD_IDS))
        if ids.is_foreign_id(fid):
            return c.Frame(fid, rng.randbytes(rng.randint(0, 8)))


def bridge_class(f: c.Frame) -> str:
    try:
        reply = c.decode_reply(f)
    except c.DecodeError as exc:
        return f"can_decode_{type(exc).__name__}"
    return "can_unknown_module" if reply.module_id not in OURS else "can_unsolicited"


def sim_class(f: c.Frame) -> str:
    mid = ids.module_of(f.arbitration_id)
    if mid is not None and mid not in OURS:
        return "can_foreign_module"
    try:
        c.decode_request(f)
    except c.DecodeError as exc:
        return f"can_malformed_{type(exc).__name__}"
    raise AssertionError(f"{f.hex()} is a valid request: not a fault to inject")


def frames(n: int, seed: int = 9):
    """n frames, in turn of each category, and what bridge and sim must count."""
    rng = random.Random(seed)
    out, kinds, at_bridge, at_sim = [], Counter(), Counter(), Counter()
    while len(out) < n:
        category = CATEGORIES[len(out) % len(CATEGORIES)]
        if category == "garbage id":
            f = garbage(rng)
            at_bridge["can_foreign_id"] += 1
            at_sim["can_foreign_id"] += 1
        elif category == "wrong echo" or rng.random() < 0.5:
            f = reply_frames(rng, category)
            at_bridge[bridge_class(f)] += 1
        else:
            f = host_frames(rng, category)
            at_sim[sim_class(f)] += 1
        out.append(f.to_message())
        kinds[category] += 1
    return out, kinds, at_bridge, at_sim


class FaultEpisodes:
    """The bridge's FAULTs on ARM_STATUS, one entry per run of FAULT statuses:
    (wall time of its first status, its message)."""

    def __init__(self):
        self.episodes: list[tuple[float, str]] = []
        self.faulted = False

    def watch(self, channel, m) -> None:
        if channel != "ARM_STATUS":
            return
        faulted = m.bridge_state == S.FAULT
        if faulted and not self.faulted:
            self.episodes.append((m.utime / 1e6, m.message))
        self.faulted = faulted


def reset_request(session: int) -> rig.bridge_request_t:
    m = rig.bridge_request_t()
    m.utime, m.session, m.request = int(time.time() * 1e6), session, rig.bridge_request_t.RESET_FAULT
    m.reason = "fault test: a FAULT during the malformed-frame flood"
    return m


def test_malformed_can_frames(arm_rig, fault_row, machine_stalls):
    mon = arm_rig.mon
    msgs, kinds, want_bridge, want_sim = frames(N)
    before = {p: mon.fresh_status(p) for p in ("arm_bridge", "sim_arm")}
    base = {p: dict(zip(s.counter_name, s.counter_value)) for p, s in before.items()}
    overflowed_before = receive_buffer_errors()
    faults = FaultEpisodes()
    mon.watchers.append(faults.watch)
    where = bus_settings()
    injector = open_bus("fault test", where["interface"], where["channel"])
    deaf(injector)
    t0, resets = time.monotonic(), 0
    try:
        batch = max(1, RATE // 200)
        for k in range(0, len(msgs), batch):
            for m in msgs[k:k + batch]:
                injector.send(m)
            due = t0 + (k + batch) / RATE
            while time.monotonic() < due:
                mon.lc.handle_timeout(1)
                if faults.faulted and resets < len(faults.episodes):
                    mon.publish("ARM_BRIDGE_REQUEST", reset_request(arm_rig.session))
                    resets += 1
    finally:
        injector.shutdown()
    seconds = time.monotonic() - t0
    mon.spin(0.5)
    if faults.faulted:          # one at the flood's very end: reset too, then judged as the others
        mon.publish("ARM_BRIDGE_REQUEST", reset_request(arm_rig.session))
        mon.spin(3.0, until=lambda: not faults.faulted)
    stalls = {t: machine_stalls(t - EXPLAINED_WITHIN_S, t) for t, _ in faults.episodes}
    unexplained = [f"{message} ({time.strftime('%H:%M:%S', time.localtime(t))})"
                   for t, message in faults.episodes if not stalls[t]]
    explained = [f"{message.split('.')[0]}, after {stalls[t][-1].describe()}"
                 for t, message in faults.episodes if stalls[t]]
    after = {p: mon.fresh_status(p, required=False) for p in ("arm_bridge", "sim_arm")}
    alive = arm_rig.alive() and all(after[p] is not None and after[p].pid == before[p].pid for p in after)
    got = {p: {k: v - base[p].get(k, 0) for k, v in zip(s.counter_name, s.counter_value)} if s else {}
           for p, s in after.items()}
    lost = receive_buffer_errors() - overflowed_before
    counted_bridge = {k: got["arm_bridge"].get(k, 0) for k in want_bridge}
    counted_sim = {k: got["sim_arm"].get(k, 0) for k in want_sim}

    # the arm still works: joint 1 at 0.3 rad/s for 1 s
    mon.spin(0.1)
    q0 = mon.latest["SIM_TRUTH"].position[0]
    seq0 = 20_000_000
    for i in range(50):
        mon.publish("ARM_COMMAND", command(arm_rig.session, seq0 + i, [0.3] + [0.0] * 6))
        mon.spin(0.02)
    mon.spin(0.3)
    moved = mon.latest["SIM_TRUTH"].position[0] - q0
    state = mon.latest["ARM_STATUS"].bridge_state
    ok = (alive and not unexplained and counted_bridge == dict(want_bridge) and counted_sim == dict(want_sim)
          and moved > 0.2 and state in (S.OK, S.WATCHDOG))
    fault_row("malformed CAN frames: arm_bridge + emulated modules",
              f"{len(msgs)} frames at {RATE}/s on the CAN bus: " + ", ".join(f"{kinds[k]} {k}" for k in CATEGORIES),
              "no crash, no fault; the bridge counts replies by class (malformed, unsolicited, unknown module, "
              "foreign id), the modules requests (malformed, foreign module, foreign id); joint 1 moved on "
              "command afterwards" if ok else f"faults {unexplained[:2]}, alive {alive}, moved {moved:.3f} rad",
              f"bridge: {sum(want_bridge.values())} for it, {sum(counted_bridge.values())} counted "
              f"({', '.join(f'{k[4:]} {v}' for k, v in sorted(counted_bridge.items()))}); modules: "
              f"{sum(want_sim.values())} for them, {sum(counted_sim.values())} counted "
              f"({', '.join(f'{k[4:]} {v}' for k, v in sorted(counted_sim.items()))}); lost to full receive "
              f"buffers: {lost}; {len(unexplained)} faults, {0 if alive else 1} crashes; "
              f"joint 1 then moved {moved:.2f} rad in 1 s; {seconds:.0f} s"
              + "".join(f"; the machine's, reset: {e}" for e in explained), ok)
    assert alive
    assert not unexplained, unexplained[:3]
    assert counted_bridge == dict(want_bridge)
    assert counted_sim == dict(want_sim)
    assert moved > 0.2 and state in (S.OK, S.WATCHDOG)


def command(session, seq, values):
    m = rig.joint_command_t()
    m.utime, m.seq, m.session, m.features_seq, m.mode = int(time.time() * 1e6), seq, session, -1, 1
    m.value, m.n = list(values), len(values)
    return m
