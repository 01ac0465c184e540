"""StallWatch tells a 100 ms stall of one vCPU from the background steal of
single ticks, from /proc/stat's own counters; a probe's late wake-up without
steal is the kernel's hold; the probe runs at FIFO 99 on its vCPU."""
import os
import subprocess
import sys
import time

from rigcommon.machine_stall import (HELD, PROBE_SLEEP_S, SLOW_LOST_S, STOLEN, TICK_S, SlowSpell, StallWatch,
                                    StallWatchThread, held_stall, read_steal)


class Counters:
    """Steal ticks per vCPU and a wall clock, advanced by the test."""

    def __init__(self):
        self.ticks, self.now = {0: 1000, 1: 2000}, 100.0

    def read(self):
        return {cpu: n * TICK_S for cpu, n in self.ticks.items()}

    def clock(self):
        return self.now


def test_a_whole_period_taken_from_one_vcpu_is_a_stall_and_single_ticks_are_not():
    c = Counters()
    watch = StallWatch(read=c.read, clock=c.clock)
    for _ in range(50):                       # 1 tick in 0.1 s on each: 10 % background
        c.now += 0.1
        c.ticks[0] += 1
        c.ticks[1] += 1
        assert watch.look() == []
    c.now += 0.1
    c.ticks[1] += round(0.1 / TICK_S)         # the host held vCPU 1 for 100 ms
    [stall] = watch.look()
    assert stall.cpu == 1 and stall.kind == STOLEN and abs(stall.seconds - 0.1) < 1e-9
    assert watch.between(c.now - 0.05, c.now + 1) == [stall]
    assert watch.between(c.now + 0.01, c.now + 1) == []
    assert "100 ms from vCPU 1" in stall.describe()


def test_a_late_look_does_not_add_up_the_background_into_a_stall():
    c = Counters()
    watch = StallWatch(read=c.read, clock=c.clock)
    c.now += 2.0                              # the watcher itself ran 2 s late
    c.ticks[0] += round(0.08 / TICK_S)        # 4 % of it stolen, in single ticks
    assert watch.look() == []
    c.now += 0.2
    c.ticks[0] += round(0.06 / TICK_S)        # 60 ms of 200: a stall
    assert [b.cpu for b in watch.look()] == [0]


def test_reads_every_vcpu_of_this_machine():
    stolen = read_steal()
    assert stolen and set(stolen) <= set(range(os.cpu_count()))
    assert all(s >= 0 for s in stolen.values())
    time.sleep(0.01)
    assert all(read_steal()[cpu] >= s for cpu, s in stolen.items())


def test_a_late_probe_wake_up_without_steal_is_the_kernels_hold():
    held = held_stall("1 1000.5000 0.0523 0.000\n")      # 52 ms late, nothing stolen
    assert held.kind == HELD and held.cpu == 1 and abs(held.seconds - 0.0523) < 1e-9
    assert abs(held.start - (1000.5 - 0.0523)) < 1e-9 and "held every real-time thread on vCPU 1" in held.describe()
    assert held_stall("0 1000.5 0.1010 0.100\n") is None  # the host's: the steal look reports it


def wakes(spell: SlowSpell, gaps_ms: list[float], t0: float = 100.0) -> list[tuple[float, float]]:
    found, now = [], t0
    for gap in gaps_ms:
        now += gap / 1e3
        if (slow := spell.wake(now, gap / 1e3)) is not None:
            found.append(slow)
    return found


def test_a_slow_spell_is_the_late_wake_ups_adding_up_to_its_threshold():
    # The 2026-12-25 spell: wake-ups 3-8 ms apart where 2 ms were asked (~50 ms lost in 100 ms).
    spell = [5.0, 7.0, 4.5, 6.0, 8.0, 5.5, 4.0, 6.5, 7.5, 5.0, 6.0, 4.5]
    found = wakes(SlowSpell(), spell)
    assert len(found) == 1
    lost, span = found[0]
    late = [g / 1e3 - PROBE_SLEEP_S for g in spell]
    k = next(i for i in range(len(late)) if sum(late[:i + 1]) >= SLOW_LOST_S)   # reported on crossing
    assert abs(lost - sum(late[:k + 1])) < 1e-9 and abs(span - sum(spell[:k + 1]) / 1e3) < 1e-9


def test_normal_jitter_and_sparse_late_wake_ups_are_no_spell():
    assert wakes(SlowSpell(), [2.06] * 5000) == []             # 60 µs late each: never counted
    assert wakes(SlowSpell(), ([2.1] * 40 + [9.0]) * 100) == []  # 7 ms lost once per ~90 ms: below 30 ms in any 100 ms


def test_a_slow_spell_line_is_a_held_stall_over_its_span():
    held = held_stall("0 2000.0 0.0500 0.000 0.1000\n")      # 50 ms lost in 100 ms, nothing stolen
    assert held.kind == HELD and abs(held.seconds - 0.05) < 1e-9 and abs(held.start - 1999.9) < 1e-9
    assert "ran its highest real-time thread late, 50 ms lost in 100 ms" in held.describe()
    assert held_stall("0 2000.0 0.0500 0.040 0.1000\n") is None   # mostly stolen: the steal look's


def test_the_probes_run_at_fifo_99_one_per_vcpu_and_stop_with_the_watch():
    thread = StallWatchThread()
    if not thread.want_probes:
        return                     # no SCHED_FIFO here: no probes, and nothing to check
    thread.start()
    try:
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and not all(
                os.sched_getscheduler(p.pid) == os.SCHED_FIFO for p in thread.probes):
            time.sleep(0.05)
        assert len(thread.probes) == len(os.sched_getaffinity(0))
        for cpu, p in zip(sorted(os.sched_getaffinity(0)), thread.probes):
            assert os.sched_getscheduler(p.pid) == os.SCHED_FIFO and os.sched_getparam(p.pid).sched_priority == 99
            assert os.sched_getaffinity(p.pid) == {cpu}
    finally:
        thread.stop()
    assert all(p.poll() is not None for p in thread.probes)


def test_the_probes_die_with_their_parent_even_by_sigkill():
    if not StallWatchThread().want_probes:
        return                     # no SCHED_FIFO here: no probes
    owner = subprocess.Popen([sys.executable, "-c", "from rigcommon.machine_stall import StallWatchThread; import time; "
                              "t = StallWatchThread(); t.start(); "
                              "print(' '.join(str(p.pid) for p in t.probes), flush=True); time.sleep(60)"],
                             stdout=subprocess.PIPE, text=True)
    probes = [int(pid) for pid in owner.stdout.readline().split()]
    assert probes
    deadline = time.monotonic() + 10          # running: at FIFO 99, past their start-up
    while time.monotonic() < deadline and not all(os.sched_getscheduler(pid) == os.SCHED_FIFO for pid in probes):
        time.sleep(0.05)
    owner.kill()
    owner.wait()
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline and any(alive(pid) for pid in probes):
        time.sleep(0.05)
    assert not any(alive(pid) for pid in probes)


def alive(pid: int) -> bool:
    try:
        state = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"
