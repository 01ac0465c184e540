"""The sim_arm process (inside tools/isolate): images reach an LCM subscriber
at the configured rate, and a client speaking plain python-can frames (built
and read by powercube.codec) resets, queries and moves every joint through it."""
import os
import select
import signal
import subprocess
import sys
import time
from collections import Counter

import can
import lcm
import numpy as np
import pytest

import rig as rigtypes
from powercube import codec as c
from rigcommon.config import load_rig
from sim_arm.simulator import SimSettings, initial_joints
from rigcommon.config import process_config

CAN_GROUP = "239.74.163.2"
LCM_URL = "udpm://239.255.76.67:7741?ttl=0&recv_buf_size=2097152"
HOME_OK, HALTED, ERROR, MOTION = c.ST_HOME_OK, c.ST_HALTED, c.ST_ERROR, c.ST_MOTION


class Listener:
    def __init__(self, url=LCM_URL):
        self.lc = lcm.LCM(url)
        self.counts = Counter()
        self.last = {}
        self.lc.subscribe(".*", self._on)

    def _on(self, channel, data):
        self.counts[channel] += 1
        self.last[channel] = data

    def spin(self, seconds, until=None):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            r, _, _ = select.select([self.lc.fileno()], [], [], 0.05)
            if r:
                self.lc.handle()
            if until is not None and until(self):
                return True
        return False


def running(listener):
    data = listener.last.get("PROCESS_STATUS")
    if data is None:
        return False
    msg = rigtypes.process_status_t.decode(data)
    return msg.name == "sim_arm" and msg.state == rigtypes.process_status_t.RUNNING


def start_sim(rig_name, *extra):
    env = dict(os.environ)
    cmd = [sys.executable, "-m", "sim_arm.main", "--rig", rig_name, "--lcm-url", LCM_URL, *extra]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def stop_sim(proc, sig=signal.SIGTERM):
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            pytest.fail(f"sim_arm did not stop on signal {sig}")
    out, err = proc.communicate()
    return proc.returncode, err


@pytest.fixture(params=["powercube7", "vertical2"])
def sim_process(request):
    listener = Listener()
    proc = start_sim(request.param)
    try:
        if not listener.spin(30, until=running):
            code, err = stop_sim(proc)
            pytest.fail(f"sim_arm never reported RUNNING (exit {code}): {err[-2000:]}")
        yield request.param, proc, listener
    finally:
        code, err = stop_sim(proc)
        assert code == 0, err[-2000:]


def test_images_and_truth_reach_lcm_at_the_configured_rate(sim_process):
    rig_name, proc, listener = sim_process
    rig = load_rig(rig_name)
    listener.counts.clear()
    seconds = 3.0
    listener.spin(seconds)
    for cam in rig.cameras:
        n = listener.counts[cam.channel]
        assert 0.5 * cam.rate_hz * seconds <= n <= 1.5 * cam.rate_hz * seconds, (cam.channel, n)
        img = rigtypes.image_t.decode(listener.last[cam.channel])
        assert (img.width, img.height) == (cam.width, cam.height)
        bpp = 3 if cam.pixel_format == "RGB8" else 1
        assert img.row_stride == cam.width * bpp and img.size == len(img.data) == img.row_stride * img.height
        assert abs(img.utime / 1e6 - time.time()) < 5.0
    truth = rigtypes.sim_truth_t.decode(listener.last["SIM_TRUTH"])
    assert truth.n == len(rig.joints) and truth.n_pixels == 2 * len(rig.cameras)
    assert np.allclose(truth.tip, rig.robot.tip(truth.position), atol=1e-12)
    for k, cam in enumerate(rig.cameras):
        assert np.allclose(truth.ee_pixel[2 * k:2 * k + 2], cam.project(truth.tip))
    # TARGET moves the target (LED on powercube7, image set point on vertical2)
    target = rigtypes.target_t()
    target.task = "test"
    if rig_name == "powercube7":
        target.kind, target.n, target.value, target.velocity = rigtypes.target_t.TASK_SPACE, 3, [0.1, 0.6, 0.2], [0.0] * 3
        want = [c.project([0.1, 0.6, 0.2]) for c in rig.cameras]
    else:
        target.kind, target.n, target.value, target.velocity = rigtypes.target_t.IMAGE, 2, [60.0, -20.0], [0.0] * 2
        want = [[159.5 + 60, 119.5 - 20]]
    listener.lc.publish("TARGET", target.encode())

    def target_seen(l):
        t = rigtypes.sim_truth_t.decode(l.last["SIM_TRUTH"])
        return np.allclose(t.target_pixel, np.concatenate(want))
    assert listener.spin(5, until=target_seen)
    if rig_name == "powercube7":
        listener.spin(0.3)
        img = rigtypes.image_t.decode(listener.last["CAMERA_LEFT"])
        rgb = np.frombuffer(img.data, np.uint8).reshape(img.height, img.width, 3).astype(int)
        green = np.clip(rgb[..., 1] - np.maximum(rgb[..., 0], rgb[..., 2]), 0, None)
        v, u = np.nonzero(green > 100)
        assert len(u) > 0 and abs(u.mean() - want[0][0]) < 1.0 and abs(v.mean() - want[0][1]) < 1.0
    status = rigtypes.process_status_t.decode(listener.last["PROCESS_STATUS"])
    metrics = dict(zip(status.metric_name, status.metric_value))
    counters = dict(zip(status.counter_name, status.counter_value))
    assert "real_time_factor" in metrics and metrics["real_time_factor"] > 0
    assert "overruns" in counters and counters["physics_steps"] > 0


class RawClient:
    """PowerCube frames on a plain python-can bus: no driver, no retries, one
    request at a time, its reply decoded (and its echo checked) by the codec."""

    def __init__(self):
        self.bus = can.Bus(interface="udp_multicast", channel=CAN_GROUP, fd=False)

    def request(self, frame, timeout=1.0):
        req = c.decode_request(frame)
        self.bus.send(frame.to_message())
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            msg = self.bus.recv(timeout=max(0.0, end - time.monotonic()))
            if msg is not None and c.answers(msg, req):
                return c.decode_reply(msg, expect=req)
        raise AssertionError(f"no reply to {frame.hex()}")

    def command(self, frame):
        assert isinstance(self.request(frame), c.CommandAck)

    def get(self, mid, pid):
        return self.request(c.get_param(mid, pid)).value

    def motion(self, mid, motion_id, value) -> c.MotionAck:
        return self.request(c.set_motion(mid, motion_id, value))

    def close(self):
        self.bus.shutdown()


def test_raw_can_client_resets_queries_and_moves_every_joint(sim_process):
    rig_name, proc, listener = sim_process
    rig = load_rig(rig_name)
    q0 = initial_joints(rig, SimSettings.from_config(process_config("sim", rig_name)))
    client = RawClient()
    try:
        ids = [j.module_id for j in rig.joints]
        for mid in ids:
            client.command(c.reset(mid))
            state = client.get(mid, c.P_STATE)
            assert not state & (ERROR | HALTED) and not state & HOME_OK  # powered up, not homed
            serial = client.get(mid, c.P_SERIAL)
            version = client.get(mid, c.P_VERSION)
            assert serial > 0 and version > 0
            vmax = client.get(mid, c.P_MAX_VEL)
            assert vmax == pytest.approx(rig.joints[ids.index(mid)].max_velocity, rel=1e-6)
            # Not homed: a velocity command is acknowledged but refused (NOT_OK in the short state).
            reply = client.motion(mid, c.FVEL_EXT, 0.2)
            assert reply.short_state & c.SS_NOT_OK
            client.command(c.home(mid))
        time.sleep(0.3)
        for k, mid in enumerate(ids):
            state = client.get(mid, c.P_STATE)
            assert state & HOME_OK and not state & (ERROR | HALTED)
            pos = client.get(mid, c.P_POSITION)
            assert pos == pytest.approx(q0[k], abs=2e-3)
        # Velocity: every joint at +0.2 rad/s for 0.5 s (extended ack: position, short state, DIO)
        for mid in ids:
            reply = client.motion(mid, c.FVEL_EXT, 0.2)
            assert reply.position is not None and not reply.short_state & c.SS_NOT_OK
        time.sleep(0.5)
        for mid in ids:
            vel = client.get(mid, c.P_VELOCITY)
            assert vel == pytest.approx(0.2, abs=0.02)
            state = client.get(mid, c.P_STATE)
            assert state & MOTION
        for mid in ids:
            assert client.motion(mid, c.FVEL, 0.0).position is None    # plain FVEL: plain ack
        time.sleep(0.2)
        moved = []
        for k, mid in enumerate(ids):
            psd = client.get(mid, c.P_POS_STATE_DIO)
            moved.append(psd.position - q0[k])
            assert not psd.short_state & c.SS_MOTION                   # MOTION over
        assert all(0.05 < m < 0.2 for m in moved), moved
        # Ramp to a position: every joint back to its start
        for k, mid in enumerate(ids):
            client.motion(mid, c.FRAMP, float(q0[k]))
        time.sleep(1.0)
        for k, mid in enumerate(ids):
            pos = client.get(mid, c.P_POSITION)
            assert pos == pytest.approx(q0[k], abs=3e-3)
        # Halt blocks motion until Reset
        client.command(c.halt(ids[0]))
        state = client.get(ids[0], c.P_STATE)
        assert state & HALTED
        reply = client.motion(ids[0], c.FVEL_EXT, 0.2)
        assert reply.short_state & c.SS_NOT_OK
    finally:
        client.close()
    # The truth on LCM saw the arm where the modules report it
    listener.spin(0.2)
    truth = rigtypes.sim_truth_t.decode(listener.last["SIM_TRUTH"])
    assert np.allclose(truth.position, q0, atol=5e-3)


def test_hide_led_window_reaches_truth():
    listener = Listener()
    proc = start_sim("vertical2", "--hide-led", "0:")
    try:
        assert listener.spin(30, until=lambda l: "SIM_TRUTH" in l.last and "CAMERA" in l.last)
        truth = rigtypes.sim_truth_t.decode(listener.last["SIM_TRUTH"])
        assert not truth.ee_visible
        img = rigtypes.image_t.decode(listener.last["CAMERA"])
        rgb = np.frombuffer(img.data, np.uint8).reshape(img.height, img.width, 3).astype(int)
        assert not np.any(rgb[..., 0] - np.maximum(rgb[..., 1], rgb[..., 2]) > 50)
    finally:
        code, err = stop_sim(proc, signal.SIGINT)
    assert code == 0, err


@pytest.mark.parametrize("args, code, text", [
    (["--rig", "no_such_rig"], 2, "no such config file"),
    (["--rig", "vertical2", "--hide-led", "5:1"], 2, "bad time window"),
    (["--rig", "vertical2", "--can-interface", "socketcan", "--can-channel", "nosuchcan0"], 4, "cannot open CAN bus"),
])
def test_clear_errors(args, code, text):
    proc = subprocess.run([sys.executable, "-m", "sim_arm.main", "--lcm-url", LCM_URL, *args],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == code, proc.stderr
    assert text in proc.stderr
