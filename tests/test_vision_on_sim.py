"""Issue 5 must-show: with sim_arm (and the bridge moving the arm), the
tracker's features agree with SIM_TRUTH's projections within 0.2 px for both
LEDs in both cameras over a few seconds of motion."""
import numpy as np

from rig_processes import Bus, sinusoid_motion, started, wait_accepting


def test_features_match_truth_during_motion(tmp_path):
    bus = Bus(keep=("VISION_FEATURES", "SIM_TRUTH"))
    with started(["sim_arm", "arm_bridge", "vision_proc"], "powercube7", tmp_path, bus):
        bus.publish_target([0.05, 0.6, 0.2])
        wait_accepting(bus)
        sinusoid_motion(bus, 4.0, 0.25, [0, 1, 3], 7)
        bus.spin(0.5)
    truth = {m.utime: m for m in bus.kept["SIM_TRUTH"]}
    ee_err, target_err, tips = [], [], []
    for f in bus.kept["VISION_FEATURES"]:
        t = truth.get(f.source_utime[0])
        if t is None or not f.paired or f.source_utime[1] != f.source_utime[0]:
            continue
        tips.append(t.tip)
        for c in range(2):
            if f.ee_valid[c]:
                ee_err.append(np.hypot(f.ee[2 * c] - t.ee_pixel[2 * c], f.ee[2 * c + 1] - t.ee_pixel[2 * c + 1]))
            if f.target_valid[c]:
                target_err.append(np.hypot(f.target[2 * c] - t.target_pixel[2 * c],
                                           f.target[2 * c + 1] - t.target_pixel[2 * c + 1]))
    tips = np.array(tips)
    assert len(tips) > 40, "too few frames matched to truth"
    assert np.ptp(tips, axis=0).max() > 0.03, "the arm did not move"
    assert len(ee_err) > 80 and len(target_err) > 80
    print(f"ee error mean {np.mean(ee_err):.3f} max {np.max(ee_err):.3f} px; "
          f"target mean {np.mean(target_err):.3f} max {np.max(target_err):.3f} px")
    assert np.max(ee_err) < 0.2 and np.max(target_err) < 0.2
