"""The figures of merit of a scored window, each defined once, here. Pure
functions over arrays: no I/O, no clock. The scenario (tasks.TaskRecord)
feeds them the samples of a window, the tables (results, report, reproduction)
print what they return and explain it with LEGEND.

Terms used in every docstring below:

* **window**: the scored phase of one task, [start_us, end_us] on the wall
  clock of the rig's publishers (LCM utime, µs since the epoch): from just
  before the first scored TARGET to the moment the scenario ends the phase.
* **tracker sample**: one VISION_FEATURES message with every LED found,
  placed at the instant its images were taken (the newest `source_utime`),
  not at the moment it reached the scenario. A sample is in the window when
  start_us ≤ image utime ≤ end_us, in whatever order the samples arrive
  (see `in_window`); the scenario waits after end_us for the features of
  images taken before it.
* **truth sample**: one SIM_TRUTH message (one per frame of the fastest
  camera, stamped with that frame's utime), in the window by the same rule.
* **|e| (pixel error)**: see `error_norm_px`.
* **tracked span**: the part of the window that r.m.s. and max figures
  cover: the whole window, except for the line, whose window ends with a hold
  at the end point (tasks.Line.hold_s) that is left out (see `tracked`).
"""
from __future__ import annotations

import numpy as np

FINAL_SAMPLES = 10
# Written into every result ("scores"): results without it were scored by the
# definitions before this module (final = last sample for line and ellipse,
# samples taken by arrival time, the line's hold inside its r.m.s.).
VERSION = 2


def error_norm_px(error) -> float:
    """|e|, the pixel error of one tracker sample: the Euclidean norm of the
    error vector over all its image coordinates. powercube7: e = target −
    end effector over the four stereo coordinates (u_left, v_left, u_right,
    v_right), so |e| = √(|e_left|² + |e_right|²) — not a per-camera mean;
    vertical2: e = reference − end effector in the centred image frame (x1,
    x2), with the reference the scenario had published by the image's
    instant (powercube7's target LED is in the same images)."""
    return float(np.linalg.norm(np.asarray(error, float)))


def in_window(utime_us, start_us: int, end_us: int) -> np.ndarray:
    """Which samples a window scores: those whose own instant (a tracker
    sample's image utime, a truth sample's utime) lies in the closed interval
    [start_us, end_us]. Arrival order and arrival time play no part: a sample
    imaged just before end_us and delivered after it is scored, one imaged
    before start_us (still in flight from the approach) is not."""
    u = np.asarray(utime_us, dtype=np.int64)
    return (u >= start_us) & (u <= end_us)


def tracked(t_s, tracked_until_s: float | None) -> np.ndarray:
    """Which samples of a window its r.m.s. and max figures cover, by the
    sample's time t_s into the window (s): all of them when tracked_until_s is
    None (positioning, ellipse, square waves), else those with t_s ≤
    tracked_until_s. The line passes the end of its motion, length / speed:
    the paper scores the tracking of a moving target, and the hold at the end
    point (a set point, the error decaying towards zero) would dilute it.
    The hold still feeds `final_error_px`."""
    t = np.asarray(t_s, float)
    return np.ones(t.shape, bool) if tracked_until_s is None else t <= tracked_until_s


def final_error_px(norms, count: int = FINAL_SAMPLES) -> float | None:
    """Final error (px): the mean |e| over the window's last `count` (10)
    tracker samples, ≈ 0.33 s at 30 Hz; None without samples.

    One definition for every task. For positioning it is the figure the
    paper's Table 3 reports ("final error", 0.24 px): the residual once the
    arm has settled (the window ends 2 s after settling), averaged over 10
    samples so that it measures the servo's floor rather than one frame of
    the tracker's ≈ 0.03 px noise. For the line, the last 10 samples lie in
    the hold at the end point: what is left of the error once the target has
    stopped there — the answer a lab engineer wants from "where did it end
    up". For the ellipse (one full period, ending where it started) and the
    square waves the target still moves, or has just stepped, at the end:
    there it is the tracking error over the window's last third of a second;
    the r.m.s. is their headline figure."""
    tail = np.asarray(norms, float)[-count:]
    return float(np.mean(tail)) if tail.size else None


def rms_error_px(norms) -> float | None:
    """r.m.s. error (px): √(mean |e|²) over the tracker samples of the tracked
    span (every sample of the window; the line without its end hold). The
    paper's tracking figure in image space (seed 1: 0.067 px line, 0.165 px
    ellipse, minimum-norm map). None without samples."""
    e = np.asarray(norms, float)
    return float(np.sqrt(np.mean(e ** 2))) if e.size else None


def rms_error_mm(mm) -> float | None:
    """r.m.s. error (mm): √(mean d²) over the truth samples of the tracked span,
    d = |tip − target| of the same instant from SIM_TRUTH (powercube7: the
    target LED's centre; vertical2: the reference's point on the arm's plane).
    Sampled by the simulator's frames, so a frame whose LEDs the tracker
    lost still counts. The paper's Cartesian tracking figure (0.7 mm line,
    0.68 mm ellipse, minimum-norm map). None without truth (a real arm)."""
    d = np.asarray([v for v in mm if v is not None], float)
    return float(np.sqrt(np.mean(d ** 2))) if d.size else None


def max_error_px(norms) -> float | None:
    """Max error (px): the largest |e| over the tracker samples of the tracked
    span; for positioning the initial step, for tracking the worst moment of
    the pursuit (the paper's Figs. 13 and 19 show ±3 px and ±1 px). None
    without samples."""
    e = np.asarray(norms, float)
    return float(np.max(e)) if e.size else None


def settle_time_s(t_s, norms, threshold_px: float, hold_s: float) -> float | None:
    """Settle time (s, positioning): the time into the window, on the image
    clock, of the first tracker sample after which |e| stays below
    threshold_px (the task's settle_error_px) through the newest sample,
    provided that lasts at least hold_s (settle_hold_s); None otherwise (not
    settled, or not yet for long enough). The scenario ends positioning 2 s
    after settle_time_s + hold_s, so the final error is that of a settled arm."""
    inside, last = None, None
    for t, e in zip(t_s, norms):
        last = float(t)
        if e < threshold_px:
            inside = last if inside is None else inside
        else:
            inside = None
    return inside if inside is not None and last - inside >= hold_s else None


def joint_limit_margin_rad(q, lo, hi) -> float | None:
    """Limit margin (rad): the smallest distance of any joint to its Table 1
    position limit over the window's truth samples (negative: a limit was
    crossed). None without truth."""
    q = np.asarray(q, float)
    return float(np.min(np.minimum(q - np.asarray(lo), np.asarray(hi) - q))) if q.size else None


def joint_speed_ratio(qd, vmax) -> float | None:
    """Speed / limit: the largest |q̇_j| / v_max,j over the joints and the
    window's truth samples (above 1: a Table 1 speed limit was exceeded). None
    without truth."""
    qd = np.asarray(qd, float)
    return float(np.max(np.abs(qd) / np.asarray(vmax))) if qd.size else None


def joint_travel_rad(q_j) -> float | None:
    """Joint travel (rad): Σ |Δq_j| over consecutive truth samples of one
    joint — the reproduction's joint-3 figure (seed 1 Figs. 15, 21: the
    weighted map should move joint 3 less). None with fewer than two samples."""
    q = np.asarray(q_j, float)
    return float(np.abs(np.diff(q)).sum()) if q.size > 1 else None


def square_wave_metrics(t_s, x, center: float, amplitude: float, frequency: float, level) -> dict:
    """Seed 2's figures of merit on the stepped axis, from the tracker's end
    effector x (centred px) at times t_s into the window: per half period
    after the first (each starts with a step of the reference), the
    steady-state error (mean |x − new level| over the half period's last
    quarter), the 10–90 % rise time and the overshoot past the new level
    (px, 0 when none), each averaged over the steps. `level(t)` is the
    reference's sign (±1) at time t.

    The rise time is the response's own: 10 % to 90 % of the way from its
    value at the step to its steady-state value (the last quarter's mean), the
    textbook definition. Measured against the reference's levels instead, a
    response that gravity leaves short of both levels "rose" in 0 s (make
    reproduce's pd on square-y: 31 px short of a 30 px step). A step after
    which the response moves less than 10 % of the reference's step has none."""
    if len(t_s) == 0:
        return {"steady_state_error_px": None, "rise_time_s": None, "overshoot_px": None}
    t, x = np.asarray(t_s, float), np.asarray(x, float)
    half = 0.5 / frequency
    steady, rises, overshoots = [], [], []
    k = 1
    while k * half < t[-1]:
        t0, t1 = k * half, min((k + 1) * half, t[-1])
        seg = (t >= t0) & (t < t1)
        if seg.sum() < 5:
            break
        new = center + amplitude * level(t0 + 1e-9)
        old = center + amplitude * level(t0 - 1e-9)
        tail = seg & (t >= t1 - 0.25 * half)
        steady.append(float(np.mean(np.abs(x[tail] - new))))
        sign = np.sign(new - old)
        start, final = x[seg][0], float(np.mean(x[tail]))
        if abs(final - start) >= 0.1 * abs(new - old):
            progress, ts = (x[seg] - start) / (final - start), t[seg]
            hit10 = ts[np.argmax(progress >= 0.1)] if np.any(progress >= 0.1) else None
            hit90 = ts[np.argmax(progress >= 0.9)] if np.any(progress >= 0.9) else None
            if hit10 is not None and hit90 is not None:
                rises.append(float(hit90 - hit10))
        overshoots.append(float(max(0.0, np.max((x[seg] - new) * sign))))
        k += 1
    mean = lambda v: float(np.mean(v)) if v else None
    return {"steady_state_error_px": mean(steady), "rise_time_s": mean(rises), "overshoot_px": mean(overshoots)}


# What each figure of the results table means, one line each: printed under
# the table (results.print_results) and in the reports.
LEGEND = {
    "final_error_px": f"final px: mean |e| over the window's last {FINAL_SAMPLES} tracker samples (every task; "
                      "positioning: the paper's Table 3 final error, the line: at the end point after its hold)",
    "rms_error_px": "rms px: √mean |e|² over the tracker samples of the tracked span (the whole window; "
                    "the line: its motion, without the hold at the end point)",
    "rms_error_mm": "rms mm: √mean |tip − target|² of the same instant (SIM_TRUTH) over the same span",
    "max_error_px": "max px: largest |e| over the same span",
    "settle_time_s": "settle s: positioning, from the window's start to the first sample after which "
                     "|e| stays below the task's settle_error_px (for at least settle_hold_s)",
    "min_joint_limit_margin_rad": "limit margin rad: smallest distance of any joint to its Table 1 limit "
                                  "over the window",
    "max_joint_speed_ratio": "speed/limit: largest |joint speed| / its Table 1 limit over the window",
    "steady_state_error_px": "steady-state px: mean |error| of the stepped axis over the last quarter of "
                             "each half period; rise s: 10–90 % of the response's own change (from its value at the "
                             "step to its steady state); overshoot px: past the new level "
                             "(averaged over the steps after the first)",
    "error": "|e|: norm of target − end effector over the four stereo image coordinates "
             "(vertical2: reference − end effector, two); a sample belongs to the window when its "
             "image was taken inside it, whenever it arrived",
}
