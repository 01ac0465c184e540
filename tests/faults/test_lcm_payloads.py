"""Malformed LCM payloads on every channel every process subscribes to:
100,000 per channel (random bytes, truncated, wrong fingerprint, corrupt
body), paced by sentinels (monitor.flood) so that none is lost in transit.
The process must not crash, must count every one in PROCESS_STATUS, and
must go on handling valid messages (the sentinels, answered in between)."""
from __future__ import annotations

import os
import time
import zlib

import pytest

import rig
from rigcommon.config import load_rig
from rig_processes import started

from .malformed import describe, payloads
from .monitor import Monitor, flood, url
from .udp import drops

N = int(os.environ.get("RIG_FAULTS_LCM_N", "100000"))
VISION_PORT, CONTROLLER_PORT = 7682, 7683
S = rig.joint_status_t


def now_us() -> int:
    return int(time.time() * 1e6)


# ---------------------------------------------------------------- valid messages
def image(width, height, seq, utime, fmt=rig.image_t.GRAY8):
    m = rig.image_t()
    m.utime, m.seq, m.width, m.height, m.pixel_format = utime, seq, width, height, fmt
    m.row_stride = width * (3 if fmt == rig.image_t.RGB8 else 1)
    m.size = m.row_stride * height
    m.data = bytes(m.size)
    return m


def features_2dof(seq):
    m = rig.vision_features_t()
    m.utime, m.seq, m.n_cameras, m.source_utime, m.source_seq = now_us(), seq, 1, [now_us()], [seq]
    m.paired, m.n, m.ee, m.target = True, 2, [200.0, 100.0], [180.0, 110.0]
    m.ee_valid, m.target_valid, m.ee_area, m.target_area = [True], [True], [20.0], [20.0]
    m.ee_xyz = m.target_xyz = [float("nan")] * 3
    return m


def status_2dof(seq):
    m = S()
    m.utime, m.seq, m.session, m.bridge_state, m.n = now_us(), seq, 1, S.OK, 2
    m.position, m.velocity, m.current, m.torque = [0.1, 0.2], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]
    m.module_state, m.command_received, m.command_applied = [2, 2], [0.0, 0.0], [0.0, 0.0]
    m.last_command_seq = -1
    return m


def target(x, task="faults"):
    m = rig.target_t()
    m.utime, m.task, m.phase, m.kind, m.n = now_us(), task, "scored", rig.target_t.TASK_SPACE, 3
    m.value, m.velocity = [x, 0.55, 0.1], [0.0] * 3
    return m


def command(session, seq, n=7, values=None, mode=rig.joint_command_t.VELOCITY, utime=None):
    m = rig.joint_command_t()
    m.utime, m.seq, m.session, m.features_seq, m.mode = utime or now_us(), seq, session, -1, mode
    m.value = list(values) if values is not None else [0.0] * n
    m.n = len(m.value)
    return m


def request(session):
    m = rig.bridge_request_t()
    m.utime, m.session, m.request, m.reason = now_us(), session, rig.bridge_request_t.RESET_FAULT, "fault suite"
    return m


VALID = {  # channel -> (type, one valid encoding to build malformed ones from)
    "CAMERA_LEFT": (rig.image_t, image(8, 6, 0, 1, rig.image_t.RGB8)),
    "CAMERA_RIGHT": (rig.image_t, image(8, 6, 0, 1, rig.image_t.RGB8)),
    "VISION_FEATURES": (rig.vision_features_t, features_2dof(0)),
    "ARM_STATUS": (S, status_2dof(0)),
    "TARGET": (rig.target_t, target(0.0)),
    "ARM_COMMAND": (rig.joint_command_t, command(1, 0)),
    "ARM_BRIDGE_REQUEST": (rig.bridge_request_t, request(1)),
}


# ---------------------------------------------------------------- processes under test
class Target:
    """One process: its monitor, the counter per channel, a sentinel and its acknowledgement."""
    name = ""
    chunk = {}
    window = 2

    def counter(self, channel):
        return f"undecodable_{channel}"


class VisionTarget(Target):
    """vision_proc alone; sentinel: a valid stereo pair, answered by one VISION_FEATURES.
    Its camera queues are liblcm's default 30: chunks of 13, two outstanding."""
    name = "vision_proc"
    chunk = {"CAMERA_LEFT": 13, "CAMERA_RIGHT": 13}

    def __init__(self, mon):
        self.mon, self.cams = mon, load_rig("powercube7").cameras
        self.seq = 1000

    def prepare(self, channel):
        self.base = self.mon.count["VISION_FEATURES"]

    def sentinel(self, i):
        self.seq += 1
        t = now_us()
        left, right = (image(c.width, c.height, self.seq, t).encode() for c in self.cams)
        self.mon.publish(self.cams[0].channel, left)
        return self.cams[1].channel, right

    def acked(self, i):
        return self.mon.count["VISION_FEATURES"] >= self.base + i + 1


class ControllerTarget(Target):
    """controller for vertical2 (law pd): every ARM_STATUS answered by one ARM_COMMAND once
    a valid VISION_FEATURES came. Queues: 200 features, 2000 statuses, 200 targets."""
    name = "controller"
    chunk = {"VISION_FEATURES": 90, "ARM_STATUS": 900, "TARGET": 90}

    def __init__(self, mon):
        self.mon, self.seq = mon, 0
        mon.publish("VISION_FEATURES", features_2dof(0))

    def prepare(self, channel):
        self.base = self.mon.count["ARM_COMMAND"]

    def sentinel(self, i):
        self.seq += 1
        return "ARM_STATUS", status_2dof(self.seq).encode()

    def acked(self, i):
        return self.mon.count["ARM_COMMAND"] >= self.base + i + 1


class SimTarget(Target):
    """sim_arm (with the bridge): a valid TARGET, seen in SIM_TRUTH.target (30 Hz). Queue 2000; 2 chunks of 400."""
    name = "sim_arm"
    chunk = {"TARGET": 400}

    def __init__(self, arm):
        self.mon, self.x0 = arm.mon, 0.0

    def counter(self, channel):
        return "target_undecodable"

    def prepare(self, channel):   # past every target sent before: each sentinel is new
        truth = self.mon.latest.get("SIM_TRUTH")
        last = truth.target[0] if truth is not None and truth.target[0] == truth.target[0] else 0.0
        self.x0 = round(max(self.x0, last) + 0.01, 6)

    def sentinel(self, i):
        return "TARGET", target(self.x0 + i * 1e-6).encode()

    def acked(self, i):
        truth = self.mon.latest.get("SIM_TRUTH")
        return truth is not None and truth.target[0] >= self.x0 + i * 1e-6 - 1e-12


class BridgeTarget(Target):
    """arm_bridge (with the sim): a valid zero-velocity ARM_COMMAND, seen as
    ARM_STATUS.last_command_seq (100 Hz). Queues 2000: 2 chunks of 400 keep far below it and below the socket buffer."""
    name = "arm_bridge"
    chunk = {"ARM_COMMAND": 400, "ARM_BRIDGE_REQUEST": 400}

    def __init__(self, arm):
        self.arm, self.mon, self.seq = arm, arm.mon, 10_000_000

    def counter(self, channel):
        return {"ARM_COMMAND": "rejected_undecodable", "ARM_BRIDGE_REQUEST": "request_undecodable"}[channel]

    def prepare(self, channel):   # past every command seq accepted before: each sentinel is new
        self.seq = max(self.seq, self.mon.latest["ARM_STATUS"].last_command_seq)
        self.first = self.seq + 1

    def sentinel(self, i):
        self.seq += 1
        return "ARM_COMMAND", command(self.arm.session, self.seq).encode()

    def acked(self, i):
        s = self.mon.latest["ARM_STATUS"]
        return s.last_command_seq >= self.first + i


@pytest.fixture(scope="module")
def vision(tmp_path_factory):
    mon = Monitor(url(VISION_PORT))
    with started(["vision_proc"], "powercube7", tmp_path_factory.mktemp("vision"), mon, lcm_url=mon.url) as procs:
        yield VisionTarget(mon), procs[0]


@pytest.fixture(scope="module")
def controller(tmp_path_factory):
    mon = Monitor(url(CONTROLLER_PORT))
    with started(["controller"], "vertical2", tmp_path_factory.mktemp("controller"), mon, law="pd",
                 lcm_url=mon.url) as procs:
        yield ControllerTarget(mon), procs[0]


@pytest.fixture
def sim(arm_rig):
    return SimTarget(arm_rig), arm_rig.proc("sim_arm")


@pytest.fixture
def bridge(arm_rig):
    return BridgeTarget(arm_rig), arm_rig.proc("arm_bridge")


CASES = [("vision", "CAMERA_LEFT"), ("vision", "CAMERA_RIGHT"),
         ("controller", "VISION_FEATURES"), ("controller", "ARM_STATUS"), ("controller", "TARGET"),
         ("sim", "TARGET"), ("bridge", "ARM_COMMAND"), ("bridge", "ARM_BRIDGE_REQUEST")]


@pytest.mark.parametrize("which, channel", CASES, ids=[f"{w}-{c}" for w, c in CASES])
def test_malformed_lcm_payloads(which, channel, request, fault_row):
    target, proc = request.getfixturevalue(which)
    mon = target.mon
    cls, valid = VALID[channel]
    data, kinds = payloads(cls, valid.encode(), N, seed=zlib.crc32(channel.encode()))
    before = mon.fresh_status(target.name)
    counter = target.counter(channel)
    base = dict(zip(before.counter_name, before.counter_value)).get(counter, 0)
    port = int(mon.url.split(":")[2].split("?")[0])
    dropped_before = drops(proc.pid, port)
    target.prepare(channel)
    stats = flood(mon, channel, data, target.sentinel, target.acked, target.chunk[channel], target.window)
    after = mon.fresh_status(target.name, required=False)
    counters = dict(zip(after.counter_name, after.counter_value)) if after else {}
    counted = counters.get(counter, 0) - base
    dropped = drops(proc.pid, port) - dropped_before if proc.exit_code() is None else 0
    alive = (proc.exit_code() is None and after is not None and after.pid == before.pid
             and after.state == rig.process_status_t.RUNNING)
    answered = stats["answered"] == stats["sentinels"]
    ok = alive and answered and counted == stats["sent"] == N
    fault_row(f"malformed LCM: {target.name} {channel}",
              f"{stats['sent']} malformed {cls.__name__} payloads on {channel} ({describe(kinds)})",
              f"no crash, each counted as {counter} in PROCESS_STATUS; the {stats['sentinels']} valid "
              f"messages in between were all handled" if ok else
              (f"still running; {counter} +{counted}" if alive else
               f"DIED ({proc.exit_code()}): {proc.tail(2)[-120:]}" if proc.exit_code() is not None else
               "no PROCESS_STATUS any more"),
              f"{stats['sent']} sent, {counted} counted, {dropped} lost in the kernel, {0 if alive else 1} crashes, "
              f"{stats['answered']}/{stats['sentinels']} valid answered, {stats['seconds']:.1f} s", ok)
    assert alive, proc.tail(30)
    assert answered and counted == stats["sent"] == N

