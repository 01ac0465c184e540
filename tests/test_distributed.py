"""The rig over three network-namespace hosts on one bridge (issue 9 item 1):
LCM crosses hosts with ttl=1, the CAN bus stays on the robot host, the guard
admits only the rig's own veth ends, and positioning converges as on one host."""
import json
import os
import subprocess
import sys

from rigcommon.config import REPO_ROOT
from rigtools.orchestration.hosts import Hosts

RIG = str(REPO_ROOT / ".venv" / "bin" / "rig")
LCM_URL = "udpm://239.255.76.67:7667?ttl=1"

LISTEN = """
import lcm, sys, can
from rigcommon.netns import require_isolated
require_isolated("probe")
lc = lcm.LCM(sys.argv[1]); got = []
lc.subscribe("PROBE", lambda c, d: got.append(d))
bus = can.Bus(interface="udp_multicast", channel="239.74.163.2", receive_own_messages=False)
print("ready", flush=True)
frames = 0
import time; end = time.monotonic() + 3
while time.monotonic() < end:
    lc.handle_timeout(50)
    frames += bus.recv(0.0) is not None
print(len(got), frames, flush=True)
"""

SEND = """
import lcm, sys, can, time
from powercube import codec
from rigcommon.netns import require_isolated
require_isolated("probe")
lc = lcm.LCM(sys.argv[1])
bus = can.Bus(interface="udp_multicast", channel="239.74.163.2")
for i in range(20):
    lc.publish("PROBE", b"x")
    bus.send(codec.get_param(1, codec.P_STATE).to_message())
    time.sleep(0.05)
"""


def test_lcm_crosses_hosts_but_can_stays_on_the_robot_host():
    env = dict(os.environ, RIG_NETNS="distributed")
    with Hosts(("robot", "vision")) as hosts:
        listener = subprocess.Popen(hosts.enter("vision", sys.executable, "-c", LISTEN, LCM_URL), env=env,
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        assert listener.stdout.readline().strip() == "ready", listener.stderr.read()
        sent = subprocess.run(hosts.enter("robot", sys.executable, "-c", SEND, LCM_URL), env=env,
                              capture_output=True, text=True, timeout=30)
        assert sent.returncode == 0, sent.stderr
        out, err = listener.communicate(timeout=30)
    lcm_messages, can_frames = map(int, out.split())
    assert lcm_messages == 20 and can_frames == 0, (out, err)


def test_the_guard_admits_a_rig_host_only_in_distributed_mode():
    code = "from rigcommon.netns import require_isolated; require_isolated('probe'); print('opened')"
    with Hosts(("robot",)) as hosts:
        plain = subprocess.run(hosts.enter("robot", sys.executable, "-c", code), capture_output=True, text=True)
        cpp = subprocess.run(hosts.enter("robot", str(REPO_ROOT / "build" / "common" / "cpp" / "lcm_smoke"),
                                         "publish-status", "1"), capture_output=True, text=True)
        env = dict(os.environ, RIG_NETNS="distributed")
        admitted = subprocess.run(hosts.enter("robot", sys.executable, "-c", code), capture_output=True, text=True,
                                  env=env)
    assert plain.returncode == 3 and "rig-eth0" in plain.stderr
    assert cpp.returncode == 3 and "rig-eth0" in cpp.stderr
    assert admitted.returncode == 0 and "opened" in admitted.stdout, admitted.stderr


def test_positioning_converges_across_three_hosts(tmp_path):
    out = tmp_path / "results.json"
    proc = subprocess.run([RIG, "run-distributed", "--rig", "powercube7", "--law", "ibvs-global", "--task",
                           "positioning", "--runs-dir", str(tmp_path), "--no-report", "--json", str(out)],
                          capture_output=True, text=True, timeout=400)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    (r,) = json.loads(out.read_text())
    assert r["final_error_px"] <= 0.5 and r["settle_time_s"] is not None, r
    assert r["min_joint_limit_margin_rad"] > 0 and r["max_joint_speed_ratio"] <= 1.0, r
    links = (tmp_path / "latest" / "links.md").read_text()
    for row in ("| robot | control | ARM_STATUS |", "| vision | control | PROCESS_STATUS |",
                "| control | robot | PROCESS_STATUS |"):
        assert row in links, links
    argv = json.loads((tmp_path / "latest" / "rig.json").read_text())["processes"]
    assert argv["sim_arm"][0] == "nsenter" and argv["vision_proc"][0] == "nsenter"
    assert argv["controller"][0] != "nsenter"
