"""kill -9 of each process in turn while the arm tracks the line: the arm
comes to rest within 100 ms through the launcher halting the modules via the
bridge (within the modules' watchdog when the bridge itself dies), no joint limit is
crossed, and the launcher names the dead process and stops the rest."""
import os
import signal
import time

import pytest

from rigcommon.config import process_config
from rigtools.orchestration.process_table import names_for

from .rig_run import limit_margin, motion_frames_after, speed_ratio, time_to_rest

VICTIMS = names_for("powercube7")       # every process of the table


def rest_bound(victim: str) -> float:
    """When the arm must be still after the kill, s. Through the launcher and the
    bridge: 0.1 s. When the bridge itself dies only the modules' watchdog stops it
    (config/sim.yaml watchdog_timeout, 80 ms after the last refresh at most), seen
    in SIM_TRUTH, which comes with the camera frames: one frame period (33 ms)
    later at worst, plus 10 ms for the halt's brake."""
    if victim != "arm_bridge":
        return 0.1
    sim = process_config("sim", "powercube7")
    return sim["watchdog_timeout"] + 1 / 30 + 0.01


@pytest.mark.parametrize("victim", VICTIMS)
def test_kill_9_during_motion(victim, tmp_path, fault_row, rig_run):
    run = rig_run("--rig", "powercube7", "--law", "ibvs-global", "--task", "line")
    run.wait_for("[line] scored")
    time.sleep(1.5)
    pid = run.pid_of(victim)
    killed_at = time.time()
    os.kill(pid, signal.SIGKILL)
    code, out, err = run.finish()
    t, q, qd = run.truth()
    speed, rest_s = time_to_rest(t, qd, killed_at)
    margin = limit_margin(q)
    within = speed_ratio(qd) <= 1.0
    reported = f"{victim} died (killed by SIGKILL)" in err
    if victim == "sim_arm":
        # The arm itself is gone: the bridge must stop commanding it and halt, not
        # drive on. From can.log: motion commands end within the module timeout
        # (0.1 s, config/bridge.yaml) plus two 10 ms cycles, and a HALT follows.
        motions, halts = motion_frames_after(run.run_dir / "can.log", killed_at)
        last_motion = (max(motions) - killed_at) if motions else 0.0
        halted = bool(halts) and (not motions or min(halts) >= max(motions))
        ok = code != 0 and reported and halted and last_motion <= 0.12 and margin > 0 and within
        figure = (f"last motion command {1e3 * last_motion:.0f} ms after the kill, then HALT: {halted}; "
                  f"launcher exit {code}")
    else:
        ok = code != 0 and reported and rest_s <= rest_bound(victim) and margin > 0 and within
        figure = f"at rest {1e3 * rest_s:.0f} ms after the kill (speed then {speed:.3f} rad/s); " \
                 f"limit margin {margin:.3f} rad; launcher exit {code}"
    fault_row(f"kill -9 {victim} during motion", f"SIGKILL to {victim} while tracking the line (ibvs-global)",
              "launcher names it, halts the arm through the bridge and stops the rest" if victim != "arm_bridge"
              else "module watchdog stops the arm; launcher names it and stops the rest", figure, ok)
    assert code != 0 and reported, err[-2000:]
    assert margin > 0 and within
    if victim == "sim_arm":
        assert halted and last_motion <= 0.12, (last_motion, halts[:3])
    else:
        assert rest_s <= rest_bound(victim), (speed, rest_s)
