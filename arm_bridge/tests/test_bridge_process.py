"""The arm_bridge process: --help, config and bus errors, a run against
emulated modules with a CAN log, reset by --request, clean SIGTERM."""
import os
import signal
import subprocess
import sys
import time

import can
import lcm

import rig
from powercube import codec as c
from powercube.canbus import enlarge_receive_buffer
from rigcommon.config import channel, load_rig
from sim_arm.module_bus import ModuleBus
from sim_arm.powercube_module import EmulatedModule

from bridge_harness import Joints

BRIDGE = [sys.executable, "-m", "arm_bridge.main"]
URL = "udpm://239.255.76.67:7690?ttl=0&recv_buf_size=2097152"


def run(args, timeout=20, env=None):
    return subprocess.run(BRIDGE + args, capture_output=True, text=True, timeout=timeout, env=env)


def lenient_config(tmp_path):
    """config/ with the module timeout raised: this test's modules share a loaded
    interpreter with the test itself and may pause for tens of ms."""
    import shutil
    import yaml
    from rigcommon.config import config_dir
    cfg = tmp_path / "config"
    shutil.copytree(config_dir(), cfg)
    bridge = yaml.safe_load((cfg / "bridge.yaml").read_text())
    bridge["vertical2"]["module_timeout_s"] = 0.5
    (cfg / "bridge.yaml").write_text(yaml.safe_dump(bridge))
    return {**os.environ, "RIG_CONFIG_DIR": str(cfg)}


def test_help():
    out = run(["--help"])
    assert out.returncode == 0
    for flag in ("--rig", "--lcm-url", "--can-interface", "--can-channel", "--can-log", "--request"):
        assert flag in out.stdout


def test_bad_rig_is_a_clear_error():
    out = run(["--rig", "nosuchrig", "--lcm-url", URL])
    assert out.returncode == 2 and "bad config" in out.stderr and "nosuchrig" in out.stderr


def test_no_modules_on_the_bus_is_a_clear_error():
    out = run(["--rig", "vertical2", "--lcm-url", URL])
    assert out.returncode == 5
    assert "module 1 (joint1) did not answer the firmware version query" in out.stderr


def test_run_log_reset_request_and_sigterm(tmp_path):
    rig_cfg = load_rig("vertical2")
    server = can.Bus(interface="udp_multicast", channel="239.74.163.2", fd=False)  # default port
    enlarge_receive_buffer(server)
    modules = [EmulatedModule(j, watchdog_timeout=0.5) for j in rig_cfg.joints]
    mbus = ModuleBus(server, modules, bitrate=1_000_000)
    env = lenient_config(tmp_path)
    joints = Joints(mbus, [0.0, 0.0])
    mbus.start()
    joints.start()
    lc = lcm.LCM(URL)
    statuses = []
    lc.subscribe(channel("status"), lambda _c, d: statuses.append(rig.joint_status_t.decode(d)))
    log_path = tmp_path / "can.log"
    proc = subprocess.Popen(BRIDGE + ["--rig", "vertical2", "--lcm-url", URL, "--can-log", str(log_path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        def wait(pred, timeout=10.0):
            end = time.monotonic() + timeout
            while time.monotonic() < end:
                lc.handle_timeout(20)
                if statuses and pred(statuses[-1]):
                    return statuses[-1]
            raise AssertionError(f"no such status; last {statuses[-1].message if statuses else None!r}")

        s = wait(lambda s: s.bridge_state == rig.joint_status_t.OK)
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            lc.handle_timeout(10)
        seq = 0
        for _ in range(30):
            m = rig.joint_command_t()
            m.utime, m.seq, m.session, m.mode = int(time.time() * 1e6), seq, s.session, 1
            m.n, m.value = 2, [0.3, -0.3]
            seq += 1
            lc.publish(channel("command"), m.encode())
            pause = time.monotonic() + 0.01
            while time.monotonic() < pause:
                lc.handle_timeout(5)
        s = wait(lambda s: s.last_command_seq >= 25)
        assert s.position[0] > 0.02 and s.position[1] < -0.02, (
            s.bridge_state, s.message, list(s.command_applied), list(s.position), s.last_command_seq)
        # a fault, then recovery through the --request flag
        mbus.bus.send(c.halt(2).to_message())
        wait(lambda s: s.bridge_state == rig.joint_status_t.FAULT)
        out = run(["--rig", "vertical2", "--lcm-url", URL, "--request", "reset", "--reason", "test"], env=env)
        assert out.returncode == 0, out.stderr
        wait(lambda s: s.bridge_state == rig.joint_status_t.OK)
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            out, err = proc.communicate(timeout=10)
        finally:
            if proc.poll() is None:
                proc.kill()
        joints.stop_event.set()
        joints.join()
        mbus.stop()
        server.shutdown()
    assert proc.returncode == 0, err
    assert all(m.state & c.ST_HALTED for m in modules)        # halted on the way out
    text = log_path.read_text()
    assert "0E1#0B11" in text and "0A1#0B11" in text and "100#07" in text
