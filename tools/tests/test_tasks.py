"""The paper's tasks as trajectories, and the figures computed from them."""
import math

import numpy as np
import pytest

from rigcommon.config import ConfigError, load_rig
from rigtools.scoring.tasks import (Ellipse, Line, Positioning, Sample, SquareWave, TaskRecord, TruthSample,
                                   load_task_file, make_task)

T0 = 1_800_000_000_000_000      # a window's start, µs (wall clock)


def at(t: float) -> int:
    """utime t seconds into the window."""
    return T0 + round(t * 1e6)


@pytest.fixture(scope="module")
def pc():
    return load_rig("powercube7")


def test_positioning_line_and_ellipse_follow_seed_1(pc):
    pos = make_task("powercube7", "positioning", pc.tasks)
    assert isinstance(pos, Positioning)
    assert pos.start.tolist() == [-0.1, 0.55, 0.15] and pos.target(3.0)[0].tolist() == [0.1, 0.75, 0.35]
    line = make_task("powercube7", "line", pc.tasks)
    assert isinstance(line, Line) and line.start.tolist() == [0.3, 0.7, 0.05]
    length = np.linalg.norm(np.array([-0.2, 0.6, 0.28]) - [0.3, 0.7, 0.05])
    end_t = length / 0.02
    p, v = line.target(end_t / 2)
    assert np.allclose(p, (np.array([0.3, 0.7, 0.05]) + [-0.2, 0.6, 0.28]) / 2)
    assert np.linalg.norm(v) == pytest.approx(0.02)
    p, v = line.target(end_t + 5)
    assert np.allclose(p, [-0.2, 0.6, 0.28]) and not v.any()
    ell = make_task("powercube7", "ellipse", pc.tasks)
    assert isinstance(ell, Ellipse)
    for t in (0.0, 3.7, 11.0):
        (x, y, z), vel = ell.target(t)
        phase = 2 * math.pi * t / ell.period
        assert (x, y, z) == pytest.approx((0.2 * math.sin(phase), 0.5 + 0.1 * math.cos(phase), 0.05))
        h = 1e-6
        num = (ell.target(t + h)[0] - ell.target(t - h)[0]) / (2 * h)
        assert np.allclose(vel, num, atol=1e-7)
    assert np.allclose(ell.start, [0.0, 0.6, 0.05])


def test_overrides_from_the_command_line(pc):
    pos = make_task("powercube7", "positioning", pc.tasks, {"start": [0, 0.5, 0.1], "goal": [0.05, 0.6, 0.2]})
    assert pos.start.tolist() == [0, 0.5, 0.1] and pos.goal.tolist() == [0.05, 0.6, 0.2]
    line = make_task("powercube7", "line", pc.tasks, {"from": [0, 0.5, 0], "to": [0.1, 0.5, 0], "duration": 3})
    assert line.start.tolist() == [0, 0.5, 0] and line.duration == 3
    with pytest.raises(KeyError, match="no task 'square-x'"):
        make_task("powercube7", "square-x", pc.tasks)


def test_a_task_file_names_its_lines_and_positionings(pc, tmp_path):
    path = tmp_path / "tasks.yaml"
    path.write_text("tasks:\n"
                    "  - {name: rline1, task: line, from: [0.1, 0.4, 0.0], to: [0.1, 0.6, 0.0]}\n"
                    "  - {name: rpos1, task: positioning, start: [0, 0.5, 0.1], goal: [0.1, 0.6, 0.2], duration: 12}\n")
    line, pos = load_task_file("powercube7", path, pc.tasks)
    assert isinstance(line, Line) and line.name == "rline1" and line.speed == 0.02
    assert line.start.tolist() == [0.1, 0.4, 0.0] and line.end.tolist() == [0.1, 0.6, 0.0]
    assert line.duration == pytest.approx(0.2 / 0.02 + 1.0)     # the traverse and the hold at its end
    assert isinstance(pos, Positioning) and pos.name == "rpos1" and pos.timeout == 12
    assert pos.start.tolist() == [0, 0.5, 0.1] and pos.goal.tolist() == [0.1, 0.6, 0.2]
    # the command line's --duration for the entries without their own, read as make_task reads it
    line, pos = load_task_file("powercube7", path, pc.tasks, duration=4)
    assert line.duration == 4 and pos.timeout == 12 and pos.duration is None


def test_a_task_file_for_vertical2_is_refused(tmp_path):
    path = tmp_path / "tasks.yaml"
    path.write_text("tasks:\n  - {name: a, task: line, from: [0, 0, 0], to: [1, 0, 0]}")
    with pytest.raises(ConfigError, match="rig vertical2 has no line or positioning task"):
        load_task_file("vertical2", path, load_rig("vertical2").tasks)


@pytest.mark.parametrize("body, says", [
    ("tasks: []", "non-empty list"),
    ("tasks:\n  - {name: a, task: ellipse, from: [0, 0, 0], to: [1, 0, 0]}", "task must be one of line, positioning"),
    ("tasks:\n  - {task: line, from: [0, 0, 0], to: [1, 0, 0]}", "needs a name"),
    ("tasks:\n  - {name: a, task: line, from: [0, 0, 0], to: [1, 0, 0]}\n"
     "  - {name: a, task: line, from: [0, 0, 0], to: [1, 0, 0]}", "needs a name of its own"),
    ("tasks:\n  - {name: a, task: line, from: [0, 0], to: [1, 0, 0]}", "from must be a point"),
    ("tasks:\n  - {name: a, task: line, from: [0, 0, .nan], to: [1, 0, 0]}", "from must be a point"),
    ("tasks:\n  - {name: a, task: positioning, start: [0, 0, 0], goal: [0, 0, 0]}", "the same point"),
    ("tasks:\n  - {name: a, task: line, from: [0, 0, 0], to: [1, 0, 0], speed: 3}", "unknown key(s) speed"),
    ("tasks:\n  - {name: a, task: line, from: [0, 0, 0], to: [1, 0, 0], duration: -1}", "duration must be"),
])
def test_a_bad_task_file_is_refused_with_its_reason(pc, tmp_path, body, says):
    path = tmp_path / "tasks.yaml"
    path.write_text(body)
    with pytest.raises(ConfigError) as err:
        load_task_file("powercube7", path, pc.tasks)
    assert says in str(err.value) and str(path) in str(err.value)


def test_square_waves_follow_seed_2():
    v2 = load_rig("vertical2")
    sx = make_task("vertical2", "square-x", v2.tasks)
    sy = make_task("vertical2", "square-y", v2.tasks)
    assert isinstance(sx, SquareWave)
    assert sx.target(0.1)[0].tolist() == [95, 15] and sx.target(1 / 0.15 * 0.75)[0].tolist() == [65, 15]
    assert sy.target(0.1)[0].tolist() == [80, 30] and sy.target(1 / 0.15 * 0.75)[0].tolist() == [80, 0]


def test_results_of_a_recorded_positioning(pc):
    task = make_task("powercube7", "positioning", pc.tasks)
    rec = TaskRecord(task, start_us=T0)
    for k in range(100):
        t = 0.1 * k
        err = 20.0 * math.exp(-t)                      # settles below 0.5 px at t = ln 40 = 3.69 s
        rec.samples.append(Sample(at(t), np.array([err, 0, 0, 0])))
        rec.truth.append(TruthSample(at(t), err * 3.0, np.zeros(7) + 0.1, np.full(7, 0.5)))
    rec.end_us = at(9.9)
    res = rec.results("powercube7", "ksom", pc.joints)
    # final: the mean over the last 10 samples (t = 9.0 … 9.9 s), as the paper's Table 3 figure
    assert res["final_error_px"] == pytest.approx(np.mean([20 * math.exp(-0.1 * k) for k in range(90, 100)]))
    assert res["max_error_px"] == pytest.approx(20)
    assert res["settle_time_s"] == pytest.approx(3.7)
    assert res["max_joint_speed_ratio"] == pytest.approx(0.5 / 2.618)
    assert res["min_joint_limit_margin_rad"] == pytest.approx(math.radians(50) + 0.1)
    assert res["rms_error_mm"] == pytest.approx(3 * res["rms_error_px"])
    assert res["samples"] == 100


def test_square_wave_figures():
    v2 = load_rig("vertical2")
    task = make_task("vertical2", "square-x", v2.tasks)
    rec = TaskRecord(task, start_us=T0, end_us=at(task.duration))
    half = 0.5 / task.frequency
    for k in range(int(task.duration * 100)):
        t = k / 100
        target = task.target(t)[0]
        since = math.fmod(t * task.frequency, 0.5) / task.frequency   # as SquareWave.level
        prev = task.target(t - since - 1e-6)[0] if t >= half else target
        # first-order response with a 2 px steady-state shortfall
        x = prev[0] + (target[0] - prev[0] - 2 * np.sign(target[0] - prev[0])) * (1 - math.exp(-since / 0.3))
        rec.features.append((at(t), np.array([x, 15.0])))
    res = rec.results("vertical2", "pd", v2.joints)
    assert res["steady_state_error_px"] == pytest.approx(2.0, abs=0.05)
    # 10 % and 90 % of the response's own 28 px (it ends 2 px short of the 30 px step): tau * ln 9
    assert res["rise_time_s"] == pytest.approx(0.3 * math.log(9), rel=0.01)
    assert res["overshoot_px"] == pytest.approx(0.0, abs=1e-9)


def test_line_rms_covers_the_motion_and_final_the_hold(pc):
    """The line's window ends with a hold at the end point: r.m.s. and max
    score the motion only, the final error is the hold's last samples."""
    task = make_task("powercube7", "line", pc.tasks, {"from": [0, 0.5, 0], "to": [0.02, 0.5, 0]})
    assert task.tracked_until_s() == pytest.approx(1.0)          # 2 cm at 2 cm/s, then the hold
    assert task.duration == pytest.approx(1.0 + task.hold_s)
    rec = TaskRecord(task, start_us=T0, end_us=at(task.duration))
    for k in range(int(task.duration * 30) + 1):
        t = k / 30
        moving = t <= 1.0
        rec.samples.append(Sample(at(t), np.array([1.0 if moving else 0.01, 0, 0, 0])))
        rec.truth.append(TruthSample(at(t), 2.0 if moving else 0.0, np.zeros(7), np.zeros(7)))
    res = rec.results("powercube7", "ksom", pc.joints)
    assert res["rms_error_px"] == pytest.approx(1.0)      # not diluted by the hold's 0.01 px
    assert res["max_error_px"] == pytest.approx(1.0)
    assert res["rms_error_mm"] == pytest.approx(2.0)
    assert res["final_error_px"] == pytest.approx(0.01)   # where the arm ended up
    assert res["tracked_s"] == pytest.approx(1.0)


def test_ellipse_window_scores_by_image_instant_in_any_arrival_order(pc):
    """Samples count when their image lies in [start, end]: one imaged before
    the start (in flight from the approach) does not, one imaged at the end
    and delivered last does, and arrival order changes nothing."""
    task = make_task("powercube7", "ellipse", pc.tasks, {"duration": 1.0})
    rec = TaskRecord(task, start_us=T0, end_us=at(1.0))
    errors = {k: 1.0 + 0.1 * k for k in range(31)}                 # image k at k/30 s
    rec.samples.append(Sample(at(-0.02), np.array([50.0, 0, 0, 0])))   # approach, arrives first
    order = list(range(31))
    order[-1], order[-2] = order[-2], order[-1]                     # the end's image overtaken
    for k in order:
        rec.samples.append(Sample(at(k / 30), np.array([0, 0, errors[k], 0])))
    rec.samples.append(Sample(at(1.0) + 1, np.array([99.0, 0, 0, 0])))   # after the end
    res = rec.results("powercube7", "ksom", pc.joints)
    assert res["samples"] == 31
    assert res["max_error_px"] == pytest.approx(errors[30])
    assert res["final_error_px"] == pytest.approx(np.mean([errors[k] for k in range(21, 31)]))
    assert res["rms_error_px"] == pytest.approx(math.sqrt(np.mean([e * e for e in errors.values()])))
    assert res["settle_time_s"] is None and "tracked_s" not in res


def test_the_kinematic_studys_random_tasks_load_as_a_task_file(pc, tmp_path):
    """ksom_experiment --print-tasks (the one definition of the random tasks) → rig run --tasks."""
    import subprocess
    from rigcommon.config import REPO_ROOT
    out = subprocess.run([str(REPO_ROOT / "build" / "controller_cpp" / "ksom_experiment"), "--print-tasks"],
                         capture_output=True, text=True, timeout=60, check=True).stdout
    path = tmp_path / "random-tasks.json"
    path.write_text(out)
    tasks = load_task_file("powercube7", path, pc.tasks)
    assert [t.name for t in tasks] == ["rline1", "rline2", "rline3", "rpos1", "rpos2", "rpos3"]
    lo = np.array([pc.workspace[a][0] for a in "xyz"])
    hi = np.array([pc.workspace[a][1] for a in "xyz"])
    for t in tasks:
        end = t.end if isinstance(t, Line) else t.goal
        for p in (t.start, end):
            assert (p > lo).all() and (p < hi).all(), (t.name, p)     # inside Table 2
