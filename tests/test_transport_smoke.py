"""DESIGN §2 / issue 2 item 9: C++ ⇄ Python over LCM udpm, python-can
udp_multicast between two processes, and lcm-spy's type database decoding the
Java types jar. Runs inside the private namespace (make test)."""
import json
import os
import shutil
import subprocess
import sys
import textwrap
import threading
import time

import can
import lcm
import pytest

import rig
from powercube import codec
from rigcommon.config import REPO_ROOT, channel, lcm_url, transport

SMOKE = REPO_ROOT / "build" / "common" / "cpp" / "lcm_smoke"


def test_cpp_status_decoded_by_python():
    lc = lcm.LCM(lcm_url())
    got = []
    sub = lc.subscribe(channel("process_status"), lambda ch, data: got.append(rig.process_status_t.decode(data)))
    proc = subprocess.Popen([str(SMOKE), "publish-status", "40"])
    try:
        deadline = time.monotonic() + 10
        while not any(m.name == "lcm_smoke" for m in got) and time.monotonic() < deadline:
            lc.handle_timeout(100)
    finally:
        proc.wait(timeout=10)
        lc.unsubscribe(sub)
    msg = next(m for m in got if m.name == "lcm_smoke")
    assert msg.state == rig.process_status_t.RUNNING and msg.message == "from C++"
    assert list(msg.counter_name) == ["published"] and list(msg.counter_value) == [msg.seq + 1]
    assert list(msg.metric_value) == [3.141592653589793] and msg.pid == proc.pid


def test_python_command_decoded_by_cpp():
    proc = subprocess.Popen([str(SMOKE), "receive-command", "10"], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"
    lc = lcm.LCM(lcm_url())
    cmd = rig.joint_command_t()
    cmd.utime, cmd.seq, cmd.session, cmd.features_seq = 5, 42, 0x1234567890ABCDEF, 41
    cmd.mode, cmd.n, cmd.value = rig.joint_command_t.VELOCITY, 7, [0.1, -0.2, 0.3, 0.0, 1e-9, -2.618, 0.0]
    out = ""
    for _ in range(50):  # the subscriber may need a moment to join the group
        lc.publish(channel("command"), cmd.encode())
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    out, _ = proc.communicate(timeout=10)
    assert proc.returncode == 0
    got = json.loads(out.strip().splitlines()[0])
    assert got == {"seq": 42, "session": 0x1234567890ABCDEF, "mode": 1, "value": cmd.value}


CAN_RECEIVER = textwrap.dedent("""
    import sys, can
    bus = can.Bus(interface="udp_multicast", channel=sys.argv[1])
    print("ready", flush=True)
    while True:
        msg = bus.recv(timeout=10)
        if msg is None:
            sys.exit(1)
        if msg.arbitration_id == int(sys.argv[2]):
            print(msg.arbitration_id, msg.data.hex(), flush=True)
            break
    bus.shutdown()
""")


def test_python_can_udp_multicast_between_processes():
    group = transport()["can"]["channel"]
    assert group.count(".") == 3, "the CAN default must be an IPv4 group"
    # PowerCube example: FVEL 0.1 rad/s with extended ack to module 3.
    frame = codec.set_motion(3, codec.FVEL_EXT, 0.1).to_message()
    proc = subprocess.Popen([sys.executable, "-c", CAN_RECEIVER, group, str(frame.arbitration_id)],
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"
    bus = can.Bus(interface="udp_multicast", channel=group)
    try:
        for _ in range(50):
            bus.send(frame)
            if proc.poll() is not None:
                break
            time.sleep(0.05)
        out, _ = proc.communicate(timeout=15)
    finally:
        bus.shutdown()
    assert proc.returncode == 0
    assert out.split() == [str(frame.arbitration_id), frame.data.hex()]


@pytest.mark.skipif(shutil.which("javac") is None, reason="no JDK")
def test_lcm_spy_type_database_decodes_the_java_jar(tmp_path):
    jar = REPO_ROOT / "build" / "rig_lcmtypes.jar"
    assert jar.exists(), "make build produces build/rig_lcmtypes.jar"
    lcm_jar = next((REPO_ROOT / ".venv").glob("lib/python3*/site-packages/share/java/lcm.jar"))
    subprocess.run(["javac", "-cp", f"{lcm_jar}", "-d", str(tmp_path),
                    str(REPO_ROOT / "tests" / "java" / "SpyTypesCheck.java")], check=True)
    msg = rig.joint_status_t()
    msg.utime, msg.seq, msg.session, msg.bridge_state, msg.message = 1, 2, 3, rig.joint_status_t.OK, "ok"
    msg.n = 2
    msg.position, msg.velocity, msg.current, msg.torque = [0.5, -0.25], [0.0, 0.1], [1.0, 2.0], [0.5, 1.0]
    msg.module_state, msg.command_mode = [0x802, 0x2], rig.joint_command_t.TORQUE
    msg.command_received, msg.command_applied = [0.1, 0.2], [0.1, 0.15]
    msg.last_command_seq = msg.last_command_utime = msg.last_features_seq = -1
    (tmp_path / "status.bin").write_bytes(msg.encode())
    out = subprocess.run(["java", "-cp", os.pathsep.join([str(lcm_jar), str(jar), str(tmp_path)]),
                          "SpyTypesCheck", str(tmp_path / "status.bin")], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "class rig.joint_status_t" in out.stdout
    assert "position = [0.5, -0.25]" in out.stdout and "command_applied = [0.1, 0.15]" in out.stdout
