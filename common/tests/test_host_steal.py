"""StealWatch tells a 100 ms stall of one vCPU from the background steal of
single ticks, from /proc/stat's own counters."""
import os
import time

from rigcommon.host_steal import TICK_S, StealWatch, read_steal


class Counters:
    """Steal ticks per vCPU and a wall clock, advanced by the test."""

    def __init__(self):
        self.ticks, self.now = {0: 1000, 1: 2000}, 100.0

    def read(self):
        return {cpu: n * TICK_S for cpu, n in self.ticks.items()}

    def clock(self):
        return self.now


def test_a_whole_period_taken_from_one_vcpu_is_a_burst_and_single_ticks_are_not():
    c = Counters()
    watch = StealWatch(read=c.read, clock=c.clock)
    for _ in range(50):                       # 1 tick in 0.1 s on each: 10 % background
        c.now += 0.1
        c.ticks[0] += 1
        c.ticks[1] += 1
        assert watch.look() == []
    c.now += 0.1
    c.ticks[1] += round(0.1 / TICK_S)         # the host held vCPU 1 for 100 ms
    [burst] = watch.look()
    assert burst.cpu == 1 and abs(burst.stolen_s - 0.1) < 1e-9
    assert watch.between(c.now - 0.05, c.now + 1) == [burst]
    assert watch.between(c.now + 0.01, c.now + 1) == []
    assert "100 ms from vCPU 1" in burst.describe()


def test_a_late_look_does_not_add_up_the_background_into_a_burst():
    c = Counters()
    watch = StealWatch(read=c.read, clock=c.clock)
    c.now += 2.0                              # the watcher itself ran 2 s late
    c.ticks[0] += round(0.08 / TICK_S)        # 4 % of it stolen, in single ticks
    assert watch.look() == []
    c.now += 0.2
    c.ticks[0] += round(0.06 / TICK_S)        # 60 ms of 200: a burst
    assert [b.cpu for b in watch.look()] == [0]


def test_reads_every_vcpu_of_this_machine():
    stolen = read_steal()
    assert stolen and set(stolen) <= set(range(os.cpu_count()))
    assert all(s >= 0 for s in stolen.values())
    time.sleep(0.01)
    assert all(read_steal()[cpu] >= s for cpu, s in stolen.items())
