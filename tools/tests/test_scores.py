"""The figures' definitions (rigtools.scoring.scores), one by one."""
import math

import numpy as np
import pytest

from rigtools.scoring import scores


def test_pixel_error_is_the_norm_over_the_four_stereo_coordinates():
    # 3 px off in the left camera's u, 4 px in the right camera's v: 5 px, not a per-camera mean of 3.5
    assert scores.error_norm_px([3.0, 0.0, 0.0, 4.0]) == pytest.approx(5.0)
    assert scores.error_norm_px([-6.0, 8.0]) == pytest.approx(10.0)        # vertical2: (x1, x2)


def test_window_is_closed_and_judged_by_the_samples_own_instant():
    utime = [99, 100, 150, 200, 201]
    assert scores.in_window(utime, 100, 200).tolist() == [False, True, True, True, False]


def test_final_error_is_the_mean_of_the_last_ten():
    e = np.arange(1.0, 26.0)                         # 1 … 25
    assert scores.final_error_px(e) == pytest.approx(np.mean(np.arange(16.0, 26.0)))
    assert scores.final_error_px([2.0, 4.0]) == pytest.approx(3.0)   # fewer than ten: all of them
    assert scores.final_error_px([]) is None


def test_rms_and_max():
    assert scores.rms_error_px([3.0, 4.0]) == pytest.approx(math.sqrt(12.5))
    assert scores.rms_error_mm([3.0, None, 4.0]) == pytest.approx(math.sqrt(12.5))   # frames without truth skipped
    assert scores.rms_error_mm([None]) is None and scores.rms_error_px([]) is None
    assert scores.max_error_px([0.5, 7.0, 1.0]) == 7.0 and scores.max_error_px([]) is None


def test_tracked_span():
    t = [0.0, 0.5, 1.0, 1.5]
    assert scores.tracked(t, None).tolist() == [True] * 4
    assert scores.tracked(t, 1.0).tolist() == [True, True, True, False]


def test_settle_time_needs_the_hold():
    t = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6]
    e = [5.0, 0.4, 0.6, 0.3, 0.2, 0.1, 0.1]        # below 0.5 px from t = 0.3 s on
    assert scores.settle_time_s(t, e, 0.5, hold_s=0.3) == pytest.approx(0.3)
    assert scores.settle_time_s(t, e, 0.5, hold_s=0.31) is None       # below for 0.3 s only
    assert scores.settle_time_s(t, e[:-1] + [0.9], 0.5, hold_s=0.0) is None   # left the band at the end


def test_joint_figures():
    q = np.array([[0.0, 1.0], [0.5, -0.9]])
    assert scores.joint_limit_margin_rad(q, [-1, -1], [1, 1]) == pytest.approx(0.0)
    assert scores.joint_limit_margin_rad(np.zeros((0, 2)), [-1, -1], [1, 1]) is None
    assert scores.joint_speed_ratio(np.array([[1.0, -3.0]]), [2.0, 2.0]) == pytest.approx(1.5)
    assert scores.joint_travel_rad([0.0, 0.2, -0.1]) == pytest.approx(0.5)
    assert scores.joint_travel_rad([0.3]) is None


def test_every_table_column_has_a_legend_line():
    from rigtools.scoring.results import COLUMNS, legend
    lines = legend([{"task": "square-x", "steady_state_error_px": 1.0}])
    for key, title, _ in COLUMNS[2:]:
        assert any(line.startswith(title + ":") for line in lines), title
    assert any(line.startswith("steady-state px:") for line in lines)
    assert lines[0].startswith("|e|:")


def test_legend_flags_results_of_older_definitions():
    from rigtools.scoring.results import legend
    assert not any("older rig" in line for line in legend([{"task": "line", "scores": scores.VERSION}]))
    assert "line" in legend([{"task": "line"}])[-1] and "older rig" in legend([{"task": "line"}])[-1]
