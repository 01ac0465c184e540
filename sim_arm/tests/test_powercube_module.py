"""The emulated PowerCube module as a state machine: frames in, frames out,
with a tiny integrator standing in for the joint (position += v·dt)."""
import math
import struct

import pytest

from powercube import codec as c
from powercube import ids
from rigcommon.kinematics import Joint
from sim_arm.powercube_module import FIRMWARE_VERSION, SERIAL_BASE, EmulatedModule

JOINT = Joint(name="j", module_id=3, min=-1.0, max=1.0, max_velocity=2.0,
              max_acceleration=10.0, max_current=5.0, torque_constant=0.4)
DT = 0.001


class Rig:
    """One module plus an ideal joint that follows its drive."""

    def __init__(self, homed=True, **kw):
        self.m = EmulatedModule(JOINT, homed=homed, **kw)
        self.t = 0.0
        self.q = 0.0
        self.m.update(self.t, self.q, 0.0)

    def send(self, frame):
        return [c.decode_reply(r) for r in self.m.handle(frame.to_message(), self.t)]

    def run(self, seconds, refresh=False):
        for _ in range(int(round(seconds / DT))):
            d = self.m.drive
            v = d.velocity if d.kind == "velocity" else 0.0
            self.q += v * DT
            self.t += DT
            if refresh and int(self.t / DT) % 20 == 0:
                self.send(c.watchdog_refresh())
            self.m.update(self.t, self.q, v)

    def state(self):
        return self.send(c.get_param(3, c.P_STATE))[0].value


def test_ignores_other_modules_and_own_replies():
    r = Rig()
    assert r.m.handle(c.reset(4).to_message(), 0.0) == []
    assert r.m.handle(c.ack_command(3, 0).to_message(), 0.0) == []


def test_reset_home_and_queries():
    r = Rig(homed=False)
    assert r.send(c.reset(3)) == [c.CommandAck(3, c.CMD_RESET)]
    assert not r.state() & c.ST_HOME_OK
    assert r.send(c.get_param(3, c.P_VERSION))[0].value == FIRMWARE_VERSION
    assert r.send(c.get_param(3, c.P_SERIAL))[0].value == SERIAL_BASE + 3
    assert r.send(c.get_param(3, c.P_MIN_POS))[0].value == pytest.approx(-1.0)
    assert r.send(c.get_param(3, c.P_MAX_CUR))[0].value == pytest.approx(5.0)
    # not homed: motion refused, ack says NOT_OK, nothing moves
    ack = r.send(c.set_motion(3, c.FVEL_EXT, 0.5))[0]
    assert ack.short_state & c.SS_NOT_OK and r.m.refused == 1
    r.run(0.1)
    assert r.q == 0.0
    assert r.send(c.home(3)) == [c.CommandAck(3, c.CMD_HOME)]
    assert r.state() & c.ST_MOTION
    r.run(0.1)
    assert r.state() & c.ST_HOME_OK
    assert r.q == 0.0  # homing does not move the emulated joint


def test_velocity_mode_respects_acceleration_and_velocity_limits():
    r = Rig()
    ack = r.send(c.set_motion(3, c.FVEL_EXT, 5.0))[0]   # beyond MaxVel 2.0
    assert ack.short_state == 0 and ack.position == 0.0
    r.run(0.05)
    assert r.m.drive.velocity == pytest.approx(0.5)       # 10 rad/s² · 0.05 s
    r.run(0.3)
    assert r.m.drive.velocity == pytest.approx(2.0)       # clipped to MaxVel
    ack = r.send(c.set_motion(3, c.FVEL_EXT, 0.0))[0]
    assert ack.short_state & c.SS_MOTION
    assert ack.position == pytest.approx(r.q, abs=1e-6)
    r.run(0.3)
    assert r.m.drive.velocity == 0.0
    pos = r.send(c.get_param(3, c.P_POS_STATE_DIO))[0].value
    assert pos.position == pytest.approx(r.q, abs=1e-6) and pos.short_state == 0


def test_set_param_changes_limit_and_refuses_read_only_or_invalid():
    r = Rig()
    assert r.send(c.set_param(3, c.P_MAX_VEL, 0.25)) == [c.SetParamAck(3, c.P_MAX_VEL)]
    r.send(c.set_motion(3, c.FVEL, 1.0))
    r.run(0.2)
    assert r.m.drive.velocity == pytest.approx(0.25)
    assert r.send(c.set_param(3, c.P_MAX_VEL, -1.0)) == []
    read_only = c.Frame(ids.set_id(3), bytes([c.CMD_SET_PARAM, c.P_POSITION]) + c.pack_param(c.P_POSITION, 0.5))
    assert r.send(read_only) == []
    assert r.send(c.get_param(3, c.P_MAX_VEL))[0].value == pytest.approx(0.25)


def test_current_mode_clips_with_curlimit():
    r = Rig()
    r.send(c.set_motion(3, c.FCUR_EXT, 2.0))
    d = r.m.drive
    assert (d.kind, d.current, d.torque) == ("current", 2.0, pytest.approx(0.8))
    assert not r.state() & c.ST_CURLIMIT
    r.send(c.set_motion(3, c.FCUR_EXT, -9.0))
    assert r.m.drive.current == -5.0 and r.m.drive.torque == pytest.approx(-2.0)
    assert r.state() & c.ST_CURLIMIT
    assert r.send(c.get_param(3, c.P_CURRENT))[0].value == -5.0
    r.send(c.set_motion(3, c.FCUR_EXT, 1.0))
    assert not r.state() & c.ST_CURLIMIT


def test_ramp_reaches_target_and_step_arrives_in_time():
    r = Rig()
    r.send(c.set_motion(3, c.FRAMP_EXT, 0.5))
    r.run(0.05)
    assert r.state() & c.ST_RAMP_ACC
    r.run(1.0)
    assert r.q == pytest.approx(0.5, abs=2e-3)
    assert r.state() & c.ST_RAMP_END
    r.send(c.set_motion(3, c.FSTEP_EXT, 0.3, time_ms=100))
    assert r.state() & c.ST_INPROGRESS
    r.run(0.1)
    assert r.q == pytest.approx(0.3, abs=3e-3)
    r.run(0.05)
    assert not r.state() & c.ST_INPROGRESS and r.m.drive.velocity == 0.0


def test_halt_blocks_motion_until_reset():
    r = Rig()
    r.send(c.set_motion(3, c.FVEL_EXT, 1.0))
    r.run(0.1)
    assert r.send(c.halt(3)) == [c.CommandAck(3, c.CMD_HALT)]
    assert r.m.drive.kind == "hold" and r.m.drive.halted
    q = r.q
    ack = r.send(c.set_motion(3, c.FVEL_EXT, 1.0))[0]
    assert ack.short_state & c.SS_NOT_OK
    r.run(0.1)
    assert r.q == q and r.state() & c.ST_HALTED
    r.send(c.reset(3))
    assert not r.state() & c.ST_HALTED
    r.send(c.set_motion(3, c.FVEL_EXT, 1.0))
    r.run(0.1)
    assert r.q > q


def test_broadcast_halt_has_no_reply():
    r = Rig()
    assert r.send(c.halt_all()) == []
    assert r.state() & c.ST_HALTED


def test_software_limit_halts_beyond_soft_and_allows_return_after_reset():
    r = Rig()
    r.send(c.set_motion(3, c.FVEL_EXT, 2.0))
    r.run(1.0)
    word = r.state()
    assert word & c.ST_BEYOND_SOFT and word & c.ST_HALTED and word & c.ST_ERROR
    assert 1.001 < r.q < 1.01
    r.send(c.reset(3))
    assert not r.state() & c.ST_BEYOND_SOFT
    r.send(c.set_motion(3, c.FVEL_EXT, -0.5))   # back inside: allowed
    r.run(0.2)
    assert r.q < 1.0 and not r.state() & c.ST_ERROR


def test_ramp_target_clipped_to_soft_limits():
    r = Rig()
    r.send(c.set_motion(3, c.FRAMP_EXT, 3.0))
    r.run(1.5)
    assert r.q == pytest.approx(1.0, abs=2e-3) and not r.state() & c.ST_ERROR


def test_watchdog_armed_by_first_refresh_and_expiry_halts_with_comm_error():
    r = Rig(watchdog_timeout=0.1)
    r.send(c.set_motion(3, c.FVEL_EXT, 0.2))
    r.run(0.3)                       # not armed yet: keeps moving
    assert not r.state() & c.ST_COMM_ERROR and not r.m.watchdog_armed
    r.send(c.watchdog_refresh())
    assert r.m.watchdog_armed
    r.run(0.3, refresh=True)         # refreshed every 20 ms: fine
    assert not r.state() & c.ST_COMM_ERROR
    r.run(0.09)
    assert not r.state() & c.ST_HALTED
    r.run(0.03)
    word = r.state()
    assert word & c.ST_COMM_ERROR and word & c.ST_HALTED and word & c.ST_ERROR
    ack = r.send(c.set_motion(3, c.FVEL_EXT, 0.2))[0]
    assert ack.short_state & c.SS_NOT_OK
    r.send(c.reset(3))
    assert not r.state() & c.ST_COMM_ERROR and not r.m.watchdog_armed


def test_watchdog_judges_silence_only_up_to_where_the_bus_was_read():
    """A refresh still queued in the emulator's socket (the emulator was
    descheduled) is not a missed refresh: silence counts up to `heard_until`."""
    r = Rig(watchdog_timeout=0.1)
    r.send(c.watchdog_refresh())
    r.send(c.set_motion(3, c.FVEL_EXT, 0.2))
    r.m.heard_until = r.t + 0.05          # the bus was last drained 50 ms after the refresh
    r.run(0.3)                            # physics goes on; no frame read since
    assert not r.state() & c.ST_COMM_ERROR
    r.m.heard_until = r.t                 # drained now: 0.3 s of real silence
    r.run(0.002)
    assert r.state() & c.ST_COMM_ERROR


def test_error_blocks_home_until_reset():
    r = Rig()
    r.m.flags |= c.ST_ERROR        # e.g. after a watchdog expiry
    r.send(c.home(3))
    assert r.m.mode == "idle" and r.m.refused == 1


def test_sync_motion_waits_for_start():
    r = Rig(config=c.CFG_SYNC_MOTION)
    r.send(c.set_motion(3, c.FVEL, 1.0))
    r.run(0.05)
    assert r.q == 0.0
    assert r.send(c.start_motion()) == []
    r.run(0.05)
    assert r.q > 0.0


def test_malformed_frame_raises_decode_error():
    r = Rig()
    with pytest.raises(c.WrongDlc):
        r.m.handle(c.Frame(ids.set_id(3), bytes([c.CMD_SET_MOTION, c.FVEL_EXT, 0])).to_message(), 0.0)
    with pytest.raises(c.BadPayload):
        nan = bytes([c.CMD_SET_MOTION, c.FVEL_EXT]) + struct.pack("<f", math.nan)
        r.m.handle(c.Frame(ids.set_id(3), nan).to_message(), 0.0)
    assert not math.isnan(r.m.drive.velocity)


def test_watchdog_excuses_the_time_the_emulator_itself_was_away():
    """The emulator off the CPU (the whole machine stalled) for 50 ms: a real
    module would have kept hearing the bus, so those 50 ms are not silence;
    the watchdog trips 50 ms later than it would have, and not at all before."""
    r = Rig(watchdog_timeout=0.1)
    r.send(c.watchdog_refresh())
    r.send(c.set_motion(3, c.FVEL_EXT, 0.2))
    r.m.excuse(0.05)
    r.run(0.14)
    assert not r.state() & c.ST_COMM_ERROR
    r.run(0.03)
    assert r.state() & c.ST_COMM_ERROR
