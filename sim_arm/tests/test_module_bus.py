"""Emulated modules on a real python-can udp_multicast bus (inside tools/isolate),
driven by a client that speaks raw python-can frames."""
import threading
import time

import can
import pytest

from powercube import codec as c
from powercube import ids
from powercube.canbus import enlarge_receive_buffer, frame_bits
from rigcommon.config import load_rig
from sim_arm.module_bus import ModuleBus
from sim_arm.powercube_module import FIRMWARE_VERSION, EmulatedModule

GROUP = "239.74.163.2"
UNKNOWN_COMMAND, UNKNOWN_PARAM = 0x44, 0x99    # in no table of powercube-protocol.md §3, §5


def udp_bus(port):
    bus = can.Bus(interface="udp_multicast", channel=GROUP, port=port, fd=False)
    enlarge_receive_buffer(bus)
    return bus


class Joints(threading.Thread):
    """Ideal joints following each module's drive at 1 kHz (stand-in for pybullet)."""

    def __init__(self, mbus):
        super().__init__(daemon=True)
        self.mbus, self.stop_event = mbus, threading.Event()
        self.q = {mid: 0.0 for mid in mbus.modules}

    def run(self):
        last = time.monotonic()
        while not self.stop_event.wait(0.001):
            now = time.monotonic()
            dt, last = now - last, now
            with self.mbus.lock:
                for mid, m in self.mbus.modules.items():
                    d = m.drive
                    v = d.velocity if d.kind == "velocity" else (0.5 * d.current if d.kind == "current" else 0.0)
                    self.q[mid] += v * dt
                    m.update(now, self.q[mid], v)


class Client:
    """Raw python-can requests, replies matched by id and echo (own frames filtered)."""

    def __init__(self, bus):
        self.bus = bus

    def ask(self, frame, timeout=1.0):
        self.bus.send(frame.to_message())
        req = c.decode_request(frame)
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            msg = self.bus.recv(timeout=max(0.0, end - time.monotonic()))
            if msg is not None and c.answers(msg, req):
                return msg
        raise AssertionError(f"no reply to {frame.hex()}")

    def value(self, mid, pid):
        return c.decode_reply(self.ask(c.get_param(mid, pid)), expect=c.GetParam(mid, pid)).value


@pytest.fixture(params=["powercube7", "vertical2"])
def rig_bus(request):
    rig = load_rig(request.param)
    port = 43200 + (0 if request.param == "powercube7" else 1)
    server, client = udp_bus(port), udp_bus(port)
    modules = [EmulatedModule(j, watchdog_timeout=0.1) for j in rig.joints]
    mbus = ModuleBus(server, modules)
    mbus.start()
    joints = Joints(mbus)
    joints.start()
    yield rig, mbus, Client(client), joints
    joints.stop_event.set()
    joints.join()
    mbus.stop()
    server.shutdown()
    client.shutdown()


def test_reset_query_home_and_move_every_joint(rig_bus):
    rig, mbus, cl, joints = rig_bus
    for j in rig.joints:
        mid = j.module_id
        assert c.decode_reply(cl.ask(c.reset(mid))) == c.CommandAck(mid, c.CMD_RESET)
        assert cl.value(mid, c.P_VERSION) == FIRMWARE_VERSION
        assert cl.value(mid, c.P_MAX_POS) == pytest.approx(j.max, abs=1e-6)
        assert cl.value(mid, c.P_MAX_VEL) == pytest.approx(j.max_velocity, abs=1e-6)
        assert not cl.value(mid, c.P_STATE) & c.ST_HOME_OK
        cl.ask(c.home(mid))
    end = time.monotonic() + 2.0
    while not all(cl.value(j.module_id, c.P_STATE) & c.ST_HOME_OK for j in rig.joints):
        assert time.monotonic() < end, "homing did not finish"
    for j in rig.joints:
        mid = j.module_id
        ack = c.decode_reply(cl.ask(c.set_motion(mid, c.FVEL_EXT, 0.4)))
        assert ack.short_state & c.SS_NOT_OK == 0
    time.sleep(0.3)
    for j in rig.joints:
        mid = j.module_id
        ack = c.decode_reply(cl.ask(c.set_motion(mid, c.FVEL_EXT, 0.0)))
        assert ack.short_state & c.SS_MOTION
        assert 0.03 < ack.position < 0.4
    time.sleep(0.2)
    for j in rig.joints:
        pos = cl.value(j.module_id, c.P_POS_STATE_DIO)
        assert pos.position == pytest.approx(cl.value(j.module_id, c.P_POSITION), abs=1e-6)
        assert cl.value(j.module_id, c.P_VELOCITY) == 0.0
    # current mode: the stand-in joint turns current into velocity
    mid = rig.joints[0].module_id
    before = cl.value(mid, c.P_POSITION)
    cl.ask(c.set_motion(mid, c.FCUR_EXT, 0.5))
    time.sleep(0.2)
    assert cl.value(mid, c.P_CURRENT) == pytest.approx(0.5)
    assert cl.value(mid, c.P_POSITION) > before + 0.01
    assert mbus.malformed == {}


def test_watchdog_over_the_bus(rig_bus):
    rig, mbus, cl, joints = rig_bus
    mid = rig.joints[-1].module_id
    with mbus.lock:
        mbus.modules[mid].flags |= c.ST_HOME_OK
    cl.ask(c.set_motion(mid, c.FVEL_EXT, 0.1))
    cl.bus.send(c.watchdog_refresh().to_message())
    end = time.monotonic() + 1.0
    while not cl.value(mid, c.P_STATE) & c.ST_COMM_ERROR:
        assert time.monotonic() < end
    assert c.decode_reply(cl.ask(c.set_motion(mid, c.FVEL_EXT, 0.1))).short_state & c.SS_NOT_OK


def test_malformed_frames_are_counted_and_not_answered():
    server, client = udp_bus(43202), udp_bus(43202)
    rig = load_rig("vertical2")
    mbus = ModuleBus(server, [EmulatedModule(j) for j in rig.joints])
    try:
        unknown_param = bytes([c.CMD_GET_PARAM, UNKNOWN_PARAM])
        client.send(c.Frame(ids.set_id(1), bytes([c.CMD_SET_MOTION, c.FVEL_EXT, 0])).to_message())
        client.send(c.Frame(ids.get_id(2), unknown_param).to_message())
        client.send(c.reset(9).to_message())                                # no module 9 here
        client.send(c.Frame(ids.ID_ALL, bytes([UNKNOWN_COMMAND])).to_message())
        client.send(c.get_param(2, c.P_STATE).to_message())
        end = time.monotonic() + 2.0
        while mbus.rx < 1 and time.monotonic() < end:
            mbus.poll(0.05)
        assert mbus.malformed == {"WrongDlc": 1, "BadPayload": 2}
        assert mbus.rx == 1 and mbus.tx == 1
        assert mbus.foreign_module == 1   # module 9
        assert unknown_param.hex(" ").upper() in mbus.last_error or f"0x{UNKNOWN_COMMAND:02X}" in mbus.last_error
    finally:
        server.shutdown()
        client.shutdown()


def test_bandwidth_model_spaces_replies_as_the_wire_would():
    server, client = udp_bus(43203), udp_bus(43203)
    rig = load_rig("powercube7")
    modules = [EmulatedModule(j, homed=True) for j in rig.joints]
    clock = [100.0]
    mbus = ModuleBus(server, modules, bitrate=500_000, clock=lambda: clock[0])
    try:
        for j in rig.joints:      # seven requests arriving at once
            mbus.dispatch(c.set_motion(j.module_id, c.FVEL_EXT, 0.0).to_message())
        t_req, t_ack = frame_bits(6) / 500_000, frame_bits(8) / 500_000
        due = sorted(t for t, _n, _m in mbus._due)
        assert mbus.tx == 0 and len(due) == 7
        assert due[0] == pytest.approx(100.0 + t_req + t_ack)
        assert [b - a for a, b in zip(due, due[1:])] == pytest.approx([t_req + t_ack] * 6)
        assert mbus.bus_time == pytest.approx(7 * (t_req + t_ack))
        for k in range(2):            # on time: each reply when its wire time ends
            clock[0] = due[k]
            mbus.poll(0.0)
            assert mbus.tx == k + 1
        # woken late, past five due times: one reply goes at once and each next one
        # an ack's wire time later, never as a burst that no bus could carry
        clock[0] = due[-1] + 0.5 * t_ack
        for sent in range(3, 8):
            mbus.poll(0.0)
            assert mbus.tx == sent
            clock[0] += 0.6 * t_ack
            mbus.poll(0.0)
            assert mbus.tx == sent      # 0.6 of a frame later: the wire is still busy
            clock[0] += 0.4 * t_ack
        got = 0
        while got < 7:
            msg = client.recv(timeout=1.0)
            assert msg is not None
            got += ids.is_reply_id(msg.arbitration_id)
    finally:
        server.shutdown()
        client.shutdown()


def test_serve_excuses_a_stall_anywhere_in_the_callers_loop():
    """A loop that serves the bus between its pieces of work: a stall of the whole
    machine while it was working (not waiting) is excused like one in its wait, and a
    loop that is merely busy for less than ABSENT_S, or that asked to wait, is not."""
    from sim_arm.module_bus import ABSENT_S
    server, client = udp_bus(43204), udp_bus(43204)
    now = [100.0]
    rig = load_rig("vertical2")
    modules = [EmulatedModule(j, watchdog_timeout=0.1) for j in rig.joints]
    mbus = ModuleBus(server, modules, clock=lambda: now[0])
    try:
        mbus.serve()
        now[0] += 0.005                      # one piece of work
        mbus.serve()
        now[0] += 0.5                        # a wait the loop asked for
        mbus.serve(slept=0.5)
        assert mbus.absences == 0
        before = modules[0]._last_refresh
        now[0] += 0.004 + ABSENT_S + 0.07    # a physics step, and the machine gone for the rest
        mbus.serve()
        # the whole gap since the last serve is excused (the step's 4 ms with it: the bus
        # was not read meanwhile either)
        assert mbus.absences == 1
        assert mbus.absent_s == pytest.approx(0.094, abs=1e-9)
        assert modules[0]._last_refresh == pytest.approx(before + 0.094, abs=1e-9)
        now[0] += 0.3                        # asked to wait 0.2 s, back 0.1 s late
        mbus.serve(slept=0.2)
        assert mbus.absences == 2 and modules[0]._last_refresh == pytest.approx(before + 0.194, abs=1e-9)
    finally:
        server.shutdown()
        client.shutdown()
