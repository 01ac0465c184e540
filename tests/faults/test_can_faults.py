"""CAN faults below the bridge: 5 % of the bridge's frames never reach the
simulated modules (the bridge goes on, counting the missing replies, and never
runs away); the modules fall silent for longer than module_timeout_s (sim_arm
stopped): FAULT, every module halted, the run stops with the reason."""
import json
import os
import signal
import time

import numpy as np

import rig
from rigtools.messages import read_log

from .rig_run import limit_margin, speed_ratio


def last_status(log, name):
    latest = None
    for e in read_log(log, "^PROCESS_STATUS$"):
        m = rig.process_status_t.decode(e.data)
        if m.name == name:
            latest = m
    return dict(zip(latest.counter_name, latest.counter_value)) if latest else {}


def test_five_percent_can_frame_loss(tmp_path, fault_row, rig_run):
    out = tmp_path / "results.json"
    run = rig_run("--rig", "powercube7", "--law", "ksom", "--task", "positioning", "--sim-can-loss", "0.05",
                 "--json", str(out))
    run.wait_for("[positioning] scored")
    code, _, err = run.finish()
    r = json.loads(out.read_text())[0] if out.exists() else {}
    log = run.run_dir / "rig.lcmlog"
    sim, bridge = last_status(log, "sim_arm"), last_status(log, "arm_bridge")
    lost, timeouts, faults = sim.get("can_lost_injected", 0), bridge.get("can_timeouts", 0), bridge.get("faults", 0)
    final = r.get("final_error_px", float("nan"))
    # exit 0: the launcher saw no FAULT while the task ran (it ends a run on one); the
    # bridge's counter also holds faults of the shutdown, which are reported, not judged.
    ok = code == 0 and final <= 0.5 and lost > 0 and timeouts > 0 and (r.get("max_joint_speed_ratio") or 2) <= 1
    fault_row("CAN frame loss 5 %", "the emulated modules drop 5 % of the bridge's frames (sim_arm --can-loss 0.05), "
              "ksom positioning", "the bridge goes on cycling, counts the missing replies, no FAULT, no run-away",
              f"{lost} frames lost, {timeouts} reply timeouts counted by the bridge, no FAULT during the task "
              f"({faults} in the whole run incl. shutdown); final "
              f"{final:.3f} px, speed/limit {r.get('max_joint_speed_ratio', float('nan')):.2f}", ok)
    assert code == 0, err[-2000:]
    assert final <= 0.5 and lost > 0 and timeouts > 0, (r, sim, bridge)


def test_silent_modules_fault_and_halt(tmp_path, fault_row, rig_run):
    run = rig_run("--rig", "powercube7", "--law", "ibvs-global", "--task", "line")
    run.wait_for("[line] scored")
    time.sleep(1.0)
    sim = run.pid_of("sim_arm")
    os.kill(sim, signal.SIGSTOP)
    time.sleep(0.5)                        # > module_timeout_s (0.1 s)
    resumed = time.time()
    os.kill(sim, signal.SIGCONT)
    code, _, err = run.finish()
    t, q, qd = run.truth()
    after = np.abs(qd[t > resumed + 0.1]).max() if (t > resumed + 0.1).any() else float("nan")
    faulted = "arm_bridge reported a fault" in err and "not answering" in err
    ok = code == 1 and faulted and after < 1e-3 and limit_margin(q) > 0 and speed_ratio(qd) <= 1
    fault_row("modules silent beyond the timeout", "sim_arm stopped (SIGSTOP) for 0.5 s while tracking the line",
              "bridge: FAULT, every module halted; rig run stops with the bridge's reason",
              f"launcher exit {code}; FAULT reported: {faulted}; max speed once the modules run again {after:.4f} rad/s",
              ok)
    assert code == 1 and faulted, err[-2000:]
    assert after < 1e-3 and limit_margin(q) > 0 and speed_ratio(qd) <= 1
    assert not (run.run_dir / "results.json").exists()
