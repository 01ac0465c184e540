"""The bridge against emulated modules on udp_multicast + LCM (tools/isolate)."""
import math
import time

import numpy as np
import pytest

import rig
from powercube import codec as c
from arm_bridge.driver import StartupError
from rigcommon.config import load_rig
from sim_arm.powercube_module import EmulatedModule

from bridge_harness import Harness, module_words_halted

S = rig.joint_status_t
V, T, CUR = rig.joint_command_t.VELOCITY, rig.joint_command_t.TORQUE, rig.joint_command_t.CURRENT


@pytest.mark.parametrize("rig_name", ["powercube7", "vertical2"])
def test_moves_each_joint_by_velocity_and_by_current(rig_name):
    with Harness(rig_name, module_timeout_s=0.3) as h:
        n = len(h.modules)
        first = h.wait_status(lambda s: s.bridge_state == S.OK)
        assert all(m.state & c.ST_HOME_OK for m in h.modules)       # startup homed them
        assert first.command_mode == 0 and first.last_command_seq == -1
        h.past_guard()
        start = list(h.wait_status(lambda s: True).position)
        first = len(h.statuses)
        h.stream([0.5] * n, 0.4)
        s = h.wait_status(lambda s: s.command_mode == V)
        assert s.bridge_state == S.OK and s.command_applied == pytest.approx([0.5] * n), s.message
        # the measured velocity over the second half of the stream: one status's estimate
        # (acks' positions over velocity_window_s) jitters with this harness's joint thread,
        # which shares one interpreter with the bridge (single values of 0.36 seen under load)
        moving = [m for m in h.statuses[first:] if m.command_mode == V]
        moving = moving[len(moving) // 2:]
        for k in range(n):
            assert s.position[k] - start[k] > 0.1, f"joint {k + 1} did not move"
            assert float(np.median([m.velocity[k] for m in moving])) == pytest.approx(0.5, abs=0.1)
        h.stream([0.0] * n, 0.2)
        mid = list(h.wait_status(lambda s: True).position)
        h.stream([-0.05] * n, 0.3, mode=T)                       # torque → current = τ / k_t
        s = h.wait_status(lambda s: s.command_mode == T)
        assert s.bridge_state == S.OK, s.message
        want_i = [-0.05 / j.torque_constant for j in h.rig.joints]
        want_i = [max(-j.max_current, x) for x, j in zip(want_i, h.rig.joints)]
        assert s.command_applied == pytest.approx([i * j.torque_constant for i, j in zip(want_i, h.rig.joints)])
        for k in range(n):
            assert s.position[k] < mid[k] - 0.01, f"joint {k + 1} did not move by current"
            assert s.current[k] == pytest.approx(want_i[k], abs=1e-6)
        h.stream([0.0] * n, 0.1, mode=CUR)
        assert h.wait_status(lambda s: s.command_mode == CUR).current == pytest.approx([0.0] * n, abs=1e-6)
        assert h.traffic and sum(t.n for t in h.traffic) > 100
        assert {d for t in h.traffic for d in t.direction} == {rig.can_frame_t.TX, rig.can_frame_t.RX}


def test_startup_guard_rejects_a_controller_left_running():
    with Harness("vertical2", module_timeout_s=0.3) as h:
        h.wait_status(lambda s: True)
        h.stream([0.3, 0.3], 0.6, period=0.01)       # starts inside the guard, never pauses
        assert h.counter("rejected_start_guard") > 20
        s = h.wait_status(lambda s: True)
        assert s.last_command_seq == -1 and s.command_mode == 0   # held still throughout
        h.spin(0.3)                                       # the controller restarts
        h.stream([0.3, 0.3], 0.1)
        assert h.wait_status(lambda s: s.command_mode == V).last_command_seq >= 0


def test_commands_before_the_first_status_are_rejected():
    h = Harness("vertical2")
    try:
        h.mbus.start()
        h.joints.start()
        h.bridge.start()
        h.command([0.1, 0.1], session=h.bridge.session)
        end = time.monotonic() + 2.0
        while h.counter("rejected_before_first_status") == 0 and time.monotonic() < end:
            h.bridge._drain_lcm()
        assert h.counter("rejected_before_first_status") == 1
        assert h.bridge.command is None
    finally:
        h.joints.stop_event.set()
        h.joints.join()
        h.mbus.stop()
        h.server.shutdown()
        h.bus.shutdown()


def test_every_rejection_is_counted_in_process_status():
    with Harness("vertical2", module_timeout_s=0.3) as h:
        h.past_guard()
        session = h.session
        h.command([0.1, 0.1], session=session ^ 1)
        h.command([0.1, 0.1], utime=int((time.time() - 2.0) * 1e6))
        h.command([0.1, math.nan])
        h.command([0.1, math.inf], mode=T)
        h.command([0.1, 0.1, 0.1])
        h.command([0.1, 0.1], mode=9)
        h.spin(1.2)
        counters = dict(zip(h.process[-1].counter_name, h.process[-1].counter_value))
        assert counters["rejected_session"] == 1
        assert counters["rejected_stale"] == 1
        assert counters["rejected_not_finite"] == 2
        assert counters["rejected_joint_count"] == 1
        assert counters["rejected_unknown_mode"] == 1
        assert h.process[-1].errors == 6
        s = h.wait_status(lambda s: True)
        assert s.last_command_seq == -1 and list(s.command_applied) == [0.0, 0.0]


def test_watchdog_zeroes_velocity_and_resumes():
    with Harness("powercube7", module_timeout_s=0.3) as h:
        h.past_guard()
        h.stream([0.4] * 7, 0.2)
        assert h.wait_status(lambda s: s.bridge_state == S.OK and s.command_applied[0] > 0.3)
        t_last = time.monotonic()
        s = h.wait_status(lambda s: s.bridge_state == S.WATCHDOG)
        assert time.monotonic() - t_last >= h.settings.command_timeout_s - 0.02
        assert list(s.command_applied) == [0.0] * 7 and "watchdog" in s.message
        h.spin(0.1)
        with h.mbus.lock:
            assert all(m.drive.velocity == 0.0 for m in h.modules)
        h.stream([0.2] * 7, 0.1)
        s = h.wait_status(lambda s: s.bridge_state == S.OK and s.command_applied[0] > 0.1)
        assert s.command_applied == pytest.approx([0.2] * 7)


def test_watchdog_holds_the_joints_in_torque_mode():
    with Harness("vertical2", module_timeout_s=0.3) as h:
        h.past_guard()
        h.stream([0.5, 0.5], 0.1, mode=T)
        s = h.wait_status(lambda s: s.bridge_state == S.WATCHDOG)
        assert list(s.command_applied) == [0.0, 0.0] and "holding" in s.message
        h.spin(0.05)
        with h.mbus.lock:       # FRAMP: each module's ramp towards a held position, no current
            assert all(m.drive.kind == "velocity" and m.drive.target_position is not None for m in h.modules)
        h.stream([0.5, 0.5], 0.1, mode=T)
        s = h.wait_status(lambda s: s.bridge_state == S.OK)
        with h.mbus.lock:
            assert all(m.drive.kind == "current" for m in h.modules)


def test_module_error_halts_all_with_clear_message_until_reset_request():
    with Harness("powercube7", module_timeout_s=0.3) as h:
        h.past_guard()
        h.stream([0.2] * 7, 0.1)
        h.bus.send(c.halt(4).to_message())               # someone halts module 4 behind our back
        s = h.wait_status(lambda s: s.bridge_state == S.FAULT)
        assert "module 4 (joint4)" in s.message and "HALTED" in s.message
        assert "RESET_FAULT" in s.message
        h.spin(0.1)
        assert module_words_halted(h)
        h.stream([0.2] * 7, 0.2)                         # commands do not clear a fault
        s = h.wait_status(lambda s: True)
        assert s.bridge_state == S.FAULT and list(s.command_applied) == [0.0] * 7
        h.request(rig.bridge_request_t.RESET_FAULT, session=h.session + 1)   # wrong session: ignored
        h.spin(0.2)
        assert h.wait_status(lambda s: True).bridge_state == S.FAULT
        h.request(rig.bridge_request_t.RESET_FAULT)
        s = h.wait_status(lambda s: s.bridge_state == S.OK)
        assert s.command_mode == 0                       # holds until the next command
        assert not any(h.module_state(k) & c.ST_HALTED for k in range(7))
        h.stream([0.2] * 7, 0.1)
        assert h.wait_status(lambda s: s.command_mode == V).bridge_state == S.OK


def test_a_not_ok_ack_whose_state_word_does_not_come_says_the_word_in_hand_is_old():
    """Module 4 halted behind the bridge's back and its state-word replies lost: the
    motion acks say NOT_OK, and the FAULT says the state word did not answer instead
    of passing the last word read (HOME_OK, from before the halt) off as the cause."""
    with Harness("powercube7", module_timeout_s=0.3) as h:
        h.past_guard()
        h.stream([0.2] * 7, 0.1)
        module = h.mbus.modules[4]
        handle = module.handle

        def state_word_lost(msg, ready):
            request = c.decode_request(msg)
            if isinstance(request, c.GetParam) and request.param == c.P_STATE:
                return []
            return handle(msg, ready)

        with h.mbus.lock:
            module.handle = state_word_lost
        h.bus.send(c.halt(4).to_message())
        s = h.wait_status(lambda s: s.bridge_state == S.FAULT)
        assert "module 4 (joint4) reports NOT_OK; its state word did not answer in time" in s.message, s.message
        assert "HALTED" not in s.message          # the word in hand predates the halt, and is labelled so


def test_module_not_answering_faults():
    with Harness("vertical2", module_timeout_s=0.05) as h:
        h.past_guard()
        with h.mbus.lock:
            del h.mbus.modules[2]
        s = h.wait_status(lambda s: s.bridge_state == S.FAULT)
        assert "module 2 (joint2) not answering" in s.message


def test_one_stalled_cycle_is_not_the_modules_silence():
    """The bridge itself off the CPU for 4× module_timeout_s inside one cycle,
    between its exchange and the silence check (where the host stopping the
    whole VM lands as often as anywhere): the modules answered that cycle and
    the next, so no FAULT. Without the count of unanswered cycles the check saw
    200 ms since the last reply and faulted."""
    with Harness("vertical2", module_timeout_s=0.05) as h:
        h.past_guard()
        take, stalled = h.bridge._take_replies, []

        def stalls_once(replies):
            replies = list(replies)
            not_ok = take(replies)
            if not stalled and any(r is not None for r, _ in replies):
                stalled.append(time.monotonic())
                time.sleep(0.2)
            return not_ok
        h.bridge._take_replies = stalls_once
        h.spin(0.5)
        assert stalled
        assert all(s.bridge_state != S.FAULT for s in h.statuses), [s.message for s in h.statuses][-3:]
        # and a module that does go quiet still faults
        with h.mbus.lock:
            del h.mbus.modules[2]
        s = h.wait_status(lambda s: s.bridge_state == S.FAULT)
        assert "module 2 (joint2) not answering" in s.message


def test_stale_values_are_flagged_before_the_module_fault():
    """A module that stops answering: its position ages on ARM_STATUS_AGE,
    ARM_STATUS turns STALE once the age passes max_value_age_s (never OK over
    old data), and FAULT follows at module_timeout_s."""
    with Harness("powercube7", module_timeout_s=0.3, max_value_age_s=0.03) as h:
        h.past_guard()
        h.stream([0.0] * 7, 0.2)
        with h.mbus.lock:
            del h.mbus.modules[3]
        s = h.wait_status(lambda s: "module 3" in s.message, timeout=1.0)
        assert s.bridge_state == S.STALE and "module 3 (joint3) position" in s.message, s.message
        h.spin(0.05)                   # its ages follow it on ARM_STATUS_AGE
        age = next(a for a in reversed(h.ages) if a.seq == s.seq)
        assert age.position_age_us[2] > 30_000 and age.max_age_us == 30_000
        assert max(age.position_age_us[k] for k in range(7) if k != 2) < 30_000
        h.wait_status(lambda s: s.bridge_state == S.FAULT, timeout=1.0)
        # every status between the last fresh one and the FAULT said STALE
        last_ok = max(k for k, m in enumerate(h.statuses) if m.bridge_state == S.OK)
        first_fault = next(k for k, m in enumerate(h.statuses) if m.bridge_state == S.FAULT)
        assert all(m.bridge_state == S.STALE for m in h.statuses[last_ok + 1:first_fault])


def test_velocity_decelerates_before_joint_limit():
    rig_cfg = load_rig("powercube7")
    start = [0.0] * 7
    start[4] = rig_cfg.joints[4].max - 0.3                 # joint 5: 0.3 rad from +90°
    with Harness("powercube7", start=start, module_timeout_s=0.3) as h:
        h.past_guard()
        cmd = [0.0] * 7
        cmd[4] = rig_cfg.joints[4].max_velocity            # full Table 1 speed (beyond it: rejected)
        peak_v, peak_q = 0.0, -10.0
        end = time.monotonic() + 0.8
        while time.monotonic() < end:
            h.command(cmd)
            h.spin(0.01)
            s = h.statuses[-1]
            peak_v = max(peak_v, max(s.command_applied))
            with h.mbus.lock:
                peak_q = max(peak_q, h.joints.q[5])
        assert peak_v <= rig_cfg.joints[4].max_velocity + 1e-9
        assert peak_q < rig_cfg.joints[4].max                         # never crossed Table 1
        assert peak_q > rig_cfg.joints[4].max - math.radians(2.0) - 0.02   # but got to the margin
        assert not h.module_state(4) & c.ST_BEYOND_SOFT
        assert h.wait_status(lambda s: True).bridge_state == S.OK


def test_startup_refuses_modules_with_looser_limits():
    rig_cfg = load_rig("vertical2")
    modules = [EmulatedModule(j) for j in rig_cfg.joints]
    modules[1].params[c.P_MAX_VEL] = 20.0
    h = Harness("vertical2", modules=modules)
    try:
        h.mbus.start()
        with pytest.raises(StartupError, match=r"module 2 \(joint2\) limits are looser.*max_velocity 20"):
            h.bridge.start()
    finally:
        h.mbus.stop()
        h.server.shutdown()
        h.bus.shutdown()


def test_halt_request_halts_until_reset_request():
    with Harness("vertical2", module_timeout_s=0.3) as h:
        h.past_guard()
        h.stream([0.2, 0.2], 0.1)
        h.request(rig.bridge_request_t.HALT)
        s = h.wait_status(lambda s: s.bridge_state == S.HALTED)
        assert "halted by ARM_BRIDGE_REQUEST" in s.message
        h.spin(0.05)
        assert module_words_halted(h)
        h.stream([0.2, 0.2], 0.1)
        assert h.wait_status(lambda s: True).bridge_state == S.HALTED
        h.request(rig.bridge_request_t.RESET_FAULT)
        h.wait_status(lambda s: s.bridge_state == S.OK)


def test_lcm_reading_is_bounded_per_cycle():
    """A backlog of ARM_COMMANDs (a flood) is read for at most DRAIN_FRACTION of a
    cycle at its start, the rest later: a flood cannot hold the control cycle."""
    from arm_bridge.bridge import DRAIN_FRACTION, QUEUE_CAPACITY
    h = Harness("powercube7")
    try:
        for _ in range(3 * QUEUE_CAPACITY):
            h.lc.publish("ARM_COMMAND", b"not a joint_command_t")
        time.sleep(0.3)                                   # liblcm's receive thread queues what fits
        t0 = time.monotonic()
        h.bridge._drain_lcm()
        took = time.monotonic() - t0
        first = h.bridge.hb.counters["rejected_undecodable"]
        assert took < DRAIN_FRACTION * h.settings.period + 0.005, took
        assert 0 < first < QUEUE_CAPACITY                  # the rest is still queued
        while h.bridge.hb.counters["rejected_undecodable"] < QUEUE_CAPACITY:
            h.bridge._drain_lcm()                         # ... and read in later cycles, every one counted
        assert h.bridge.hb.counters["rejected_undecodable"] == QUEUE_CAPACITY
    finally:
        h.server.shutdown()
        h.bus.shutdown()
