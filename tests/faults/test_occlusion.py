"""The end-effector LED is dark for 1 s while the arm moves to the positioning
goal (sim_arm toggles it on SIGUSR1): the controller holds the arm still, then
resumes when the LED is back and converges."""
import json
import os
import signal
import time

import numpy as np

from .rig_run import limit_margin, speed_ratio

DARK_S = 1.0


def test_led_occluded_for_a_second(tmp_path, fault_row, rig_run):
    out = tmp_path / "results.json"
    run = rig_run("--rig", "powercube7", "--law", "ksom", "--task", "positioning", "--json", str(out))
    run.wait_for("[positioning] scored")
    sim = run.pid_of("sim_arm")
    # The step to the goal starts with the phase's first line; measured at Kp 6
    # the joints peak near 2 rad/s 0.3 s in and are below 0.05 rad/s from 0.8 s.
    time.sleep(0.2)
    dark_at = time.time()
    os.kill(sim, signal.SIGUSR1)
    time.sleep(DARK_S)
    lit_at = time.time()
    os.kill(sim, signal.SIGUSR1)
    code, stdout, err = run.finish()
    t, q, qd = run.truth()
    speed = np.abs(qd).max(axis=1)
    moving_before = float(speed[(t > dark_at - 0.2) & (t <= dark_at)].max())
    # Holding: zero velocity commanded as soon as the features are invalid; the
    # modules decelerate at their max_acceleration, so judge from 0.5 s on.
    held = float(speed[(t > dark_at + 0.5) & (t < lit_at)].max())
    moved_after = float(speed[t > lit_at].max()) if (t > lit_at).any() else 0.0
    r = json.loads(out.read_text())[0] if out.exists() else {}
    final = r.get("final_error_px", float("nan"))
    ok = (code == 0 and moving_before > 0.05 and held < 1e-3 and final <= 0.5 and limit_margin(q) > 0
          and speed_ratio(qd) <= 1)
    fault_row("LED occluded for 1 s during positioning", "sim_arm darkens the end-effector LED for 1 s (SIGUSR1) "
              "while the arm moves to the goal (ksom)",
              "controller holds (zero velocity), resumes when the LED is back, converges",
              f"speed before {moving_before:.2f} rad/s, max while dark (from 0.5 s) {held:.4f} rad/s, "
              f"after {moved_after:.2f} rad/s; final error {final:.3f} px", ok)
    assert code == 0, err[-2000:]
    assert moving_before > 0.05 and held < 1e-3, (moving_before, held)
    assert final <= 0.5 and limit_margin(q) > 0 and speed_ratio(qd) <= 1, r
