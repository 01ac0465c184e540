"""`make lcm-spy` (issue 7 item 6): LCM's own lcm-spy starts inside the rig's
namespace on a display (Xvfb here) with the project's jar on its CLASSPATH,
finds every rig type, and keeps running while the rig publishes."""
import glob
import os
import subprocess
import time

import lcm

import rig
from rigcommon.config import REPO_ROOT, lcm_url


def test_make_lcm_spy_finds_the_rig_types_on_a_display(tmp_path):
    display = ":91"
    xvfb = subprocess.Popen(["Xvfb", display, "-screen", "0", "1024x768x24", "-nolisten", "tcp"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    pidfile = tmp_path / "rig.pid"
    pidfile.write_text(f"{os.getpid()}\n")        # "the rig": this test's namespace
    spy = None
    try:
        deadline = time.monotonic() + 10
        while not os.path.exists(f"/tmp/.X11-unix/X{display[1:]}") and time.monotonic() < deadline:
            time.sleep(0.1)
        env = dict(os.environ, DISPLAY=display, RIG_PIDFILE=str(pidfile))
        spy = subprocess.Popen(["make", "-s", "-C", str(REPO_ROOT), "lcm-spy"], env=env, stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True, start_new_session=True)
        lc = lcm.LCM(lcm_url())
        msg = rig.target_t()
        msg.task, msg.phase, msg.kind, msg.n, msg.value, msg.velocity = "t", "scored", rig.target_t.IMAGE, 2, [1, 2], [0, 0]
        end = time.monotonic() + 12
        while time.monotonic() < end:
            msg.seq += 1
            lc.publish("TARGET", msg.encode())
            time.sleep(0.05)
        alive = spy.poll() is None
    finally:
        if spy is not None and spy.poll() is None:
            os.killpg(spy.pid, 15)
        out = spy.communicate(timeout=20)[0] if spy is not None else ""
        xvfb.terminate()
        xvfb.wait(timeout=10)
    n_types = len(glob.glob(str(REPO_ROOT / "lcmtypes" / "*.lcm")))
    assert alive, out
    found = [line for line in out.splitlines() if line.startswith("Found ") and "LCM types" in line]
    assert found and int(found[-1].split()[1]) >= n_types, out
    assert "Exception" not in out, out
