"""Real-time pacing logic (no clock: wall times are given)."""
import pytest

from sim_arm.pacing import Pacer


def test_steps_follow_the_wall_clock():
    p = Pacer(time_step=1e-3, max_lag=0.05)
    p.start(100.0)
    assert p.steps_due(100.0) == 0
    assert p.steps_due(100.0105) == 10
    p.stepped(10)
    assert p.sim_time == pytest.approx(0.010)
    assert p.steps_due(100.0105) == 0
    assert p.next_step_wall() == pytest.approx(100.011)
    assert p.overruns == 0


def test_batches_are_capped_and_overruns_rebase():
    p = Pacer(time_step=1e-3, max_lag=0.05, max_batch=20)
    p.start(0.0)
    assert p.steps_due(0.030) == 20          # behind a slow render: a capped batch
    p.stepped(20)
    assert p.steps_due(0.030) == 10
    p.stepped(10)
    assert p.steps_due(1.0) == 1             # 970 ms behind: overrun, rebase
    assert p.overruns == 1
    assert p.lag(1.0) == pytest.approx(1e-3)


def test_real_time_factor():
    p = Pacer(time_step=1e-3)
    p.start(10.0)
    assert p.real_time_factor(10.0) is None
    p.stepped(500)
    assert p.real_time_factor(11.0) == pytest.approx(0.5)
    p.stepped(1000)
    assert p.real_time_factor(12.0) == pytest.approx(1.0)
