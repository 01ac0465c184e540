"""The codec against the byte-exact examples of powercube-protocol.md §11,
round trips over seeded random values, and each decode error."""
import math
import struct

import numpy as np
import pytest

from powercube import codec as c


def hexbytes(text: str) -> bytes:
    return bytes.fromhex(text)


# ------------------------------------------------------------ §11 worked examples
def test_velocity_extended_module3():
    frame = c.set_motion(3, c.FVEL_EXT, 0.1)
    assert frame == c.Frame(0x0E3, hexbytes("0B 11 CD CC CC 3D"))
    assert frame.dlc == 6
    req = c.decode_request(frame)
    assert req == c.SetMotion(3, c.FVEL_EXT, struct.unpack("<f", struct.pack("<f", 0.1))[0])
    assert req.kind == "velocity" and req.extended
    reply = c.Frame(0x0A3, hexbytes("0B 11 00 00 00 3F 10 00"))
    assert c.ack_motion(3, c.FVEL_EXT, 0.5, c.SS_MOTION, 0) == reply
    ack = c.decode_reply(reply, expect=req)
    assert ack == c.MotionAck(3, c.FVEL_EXT, 0.5, c.SS_MOTION, 0)
    assert c.short_state_names(ack.short_state) == ["MOTION"]


def test_velocity_plain_and_sync_start():
    assert c.set_motion(3, c.FVEL, 0.1) == c.Frame(0x0E3, hexbytes("0B 07 CD CC CC 3D"))
    assert c.start_motion() == c.Frame(0x100, hexbytes("0F"))
    assert c.decode_request(c.Frame(0x100, hexbytes("0F"))) == c.Command(None, c.CMD_START_MOTION)
    assert c.decode_request(c.Frame(0x100, hexbytes("0F 00"))) == c.Command(None, c.CMD_START_MOTION)


def test_actual_position_module5():
    assert c.get_param(5, c.P_POSITION) == c.Frame(0x0C5, hexbytes("0A 3C"))
    reply = c.Frame(0x0A5, hexbytes("0A 3C 19 04 9E BF"))
    value = c.decode_reply(reply, module_id=5, expect=c.GetParam(5, c.P_POSITION))
    assert value.param == c.P_POSITION and value.value == pytest.approx(-1.2345, abs=1e-7)
    assert c.ack_get(5, c.P_POSITION, -1.2345) == reply


def test_state_word_module5():
    assert c.get_param(5, c.P_STATE) == c.Frame(0x0C5, hexbytes("0A 27"))
    reply = c.Frame(0x0A5, hexbytes("0A 27 02 08 00 00"))
    value = c.decode_reply(reply, expect=c.GetParam(5, c.P_STATE))
    assert value.value == 0x00000802
    assert c.state_names(value.value) == ["HOME_OK", "MOTION"]
    assert c.describe_state(value.value) == "0x00000802 (HOME_OK|MOTION)"
    assert c.ack_get(5, c.P_STATE, 0x802) == reply


def test_step_module2():
    frame = c.set_motion(2, c.FSTEP_EXT, 0.25, time_ms=60)
    assert frame == c.Frame(0x0E2, hexbytes("0B 10 00 00 80 3E 3C 00"))
    assert c.decode_request(frame) == c.SetMotion(2, c.FSTEP_EXT, 0.25, 60)


def test_halt_all_and_reset_module4():
    assert c.halt_all() == c.Frame(0x100, hexbytes("02"))
    assert c.decode_request(c.halt_all()) == c.Command(None, c.CMD_HALT)
    assert c.reset(4) == c.Frame(0x0E4, hexbytes("00"))
    assert c.decode_request(c.reset(4)) == c.Command(4, c.CMD_RESET)
    assert c.ack_command(4, c.CMD_RESET) == c.Frame(0x0A4, hexbytes("00"))
    assert c.decode_reply(c.Frame(0x0A4, hexbytes("00")), expect=c.Command(4, c.CMD_RESET)) \
        == c.CommandAck(4, c.CMD_RESET)


def test_watchdog_home_halt_frames():
    assert c.watchdog_refresh() == c.Frame(0x100, hexbytes("07"))
    assert c.home(1) == c.Frame(0x0E1, hexbytes("01"))
    assert c.halt(31) == c.Frame(0x0FF, hexbytes("02"))


def test_set_param_and_ack():
    frame = c.set_param(7, c.P_MAX_VEL, 0.5)
    assert frame == c.Frame(0x0E7, hexbytes("08 48 00 00 00 3F"))
    assert c.decode_request(frame) == c.SetParam(7, c.P_MAX_VEL, 0.5)
    assert c.decode_reply(c.ack_set(7, c.P_MAX_VEL), expect=c.SetParam(7, c.P_MAX_VEL, 0.5)) \
        == c.SetParamAck(7, c.P_MAX_VEL)
    cfg = c.set_param(1, c.P_CONFIG, c.CFG_SYNC_MOTION)
    assert cfg.data == hexbytes("08 39 00 00 00 08")


def test_plain_motion_ack():
    ack = c.ack_motion(2, c.FCUR)
    assert ack == c.Frame(0x0A2, hexbytes("0B 08 64"))
    assert c.decode_reply(ack) == c.MotionAck(2, c.FCUR)
    assert c.decode_reply(c.Frame(0x0A2, hexbytes("0B 08"))) == c.MotionAck(2, c.FCUR)


def test_short_state_of_word():
    assert c.short_state_of(c.ST_HOME_OK) == 0
    assert c.short_state_of(0) == c.SS_NOT_OK  # not homed
    assert c.short_state_of(c.ST_HOME_OK | c.ST_HALTED) == c.SS_NOT_OK
    assert c.short_state_of(c.ST_HOME_OK | c.ST_MOTION | c.ST_RAMP_END) == c.SS_MOTION | c.SS_RAMP_END


# ------------------------------------------------------------ round trips
def test_round_trip_motions_and_params():
    rng = np.random.default_rng(20261213)
    f32 = lambda x: struct.unpack("<f", struct.pack("<f", x))[0]  # noqa: E731
    for _ in range(500):
        mid = int(rng.integers(1, 32))
        value = float(rng.uniform(-10, 10))
        motion = int(rng.choice(list(c.MOTION_KIND)))
        time_ms = int(rng.integers(0, 65536)) if c.MOTION_KIND[motion] == "step" else None
        req = c.decode_request(c.set_motion(mid, motion, value, time_ms))
        assert req == c.SetMotion(mid, motion, f32(value), time_ms)
        pos, ss, dio = float(rng.uniform(-7, 7)), int(rng.integers(0, 256)), int(rng.integers(0, 256))
        ack = c.decode_reply(c.ack_motion(mid, motion, pos, ss, dio), expect=req)
        if motion in c.EXTENDED_MOTIONS:
            assert (ack.position, ack.short_state, ack.dio) == (f32(pos), ss, dio)
        else:
            assert ack.position is None
        pid = int(rng.choice(list(c.PARAMS)))
        fmt = c.PARAMS[pid][1]
        if fmt == "psd":
            v = (f32(pos), ss, dio)
        elif fmt == "<f":
            v = f32(value)
        else:
            v = int(rng.integers(0, 1 << (8 * struct.calcsize(fmt))))
        got = c.decode_reply(c.ack_get(mid, pid, v), expect=c.decode_request(c.get_param(mid, pid)))
        assert (tuple(vars(got.value).values()) if fmt == "psd" else got.value) == v
        if c.PARAMS[pid][2]:
            assert c.decode_request(c.set_param(mid, pid, v)) == c.SetParam(mid, pid, v)


def test_round_trip_state_words():
    rng = np.random.default_rng(7)
    for word in rng.integers(0, 1 << 28, size=200):
        word = int(word)
        value = c.decode_reply(c.ack_get(9, c.P_STATE, word)).value
        assert value == word
        names = c.state_names(word)
        assert sum(c.STATE_BITS[n] for n in names) == word


# ------------------------------------------------------------ decode errors
@pytest.mark.parametrize("frame, error, text", [
    (c.Frame(0x0A3, hexbytes("0B 11 00 00 00 3F 10 00")), c.WrongId, "not a host→module id"),
    (c.Frame(0x200, hexbytes("00")), c.WrongId, "0x200"),
    (c.Frame(0x0E3, hexbytes("0B 11 CD CC CC")), c.WrongDlc, "DLC 6, got 5"),
    (c.Frame(0x0E2, hexbytes("0B 10 00 00 80 3E")), c.WrongDlc, "FSTEP needs DLC 8"),
    (c.Frame(0x0C5, hexbytes("0A 3C 00")), c.WrongDlc, "get-param needs DLC 2"),
    (c.Frame(0x0E1, b""), c.WrongDlc, "empty"),
    (c.Frame(0x0E1, hexbytes("08 48 00 00")), c.WrongDlc, "set-param 0x48"),
    (c.Frame(0x0E1, hexbytes("0B 11 00 00 C0 7F")), c.BadPayload, "not a finite"),
    (c.Frame(0x0E1, hexbytes("0B 55 00 00 00 00")), c.BadPayload, "unknown motion 0x55"),
    (c.Frame(0x0E1, hexbytes("33")), c.BadPayload, "unknown command 0x33"),
    (c.Frame(0x0C1, hexbytes("0A 99")), c.BadPayload, "unknown parameter 0x99"),
    (c.Frame(0x0C1, hexbytes("08 3C")), c.BadPayload, "not 0x0A"),
    (c.Frame(0x100, hexbytes("0A")), c.BadPayload, "not a broadcast"),
    (c.Frame(0x100, hexbytes("07 01")), c.BadPayload, "second byte"),
])
def test_request_errors(frame, error, text):
    with pytest.raises(error, match=text):
        c.decode_request(frame)


def test_reply_errors():
    good = c.Frame(0x0A5, hexbytes("0A 3C 19 04 9E BF"))
    with pytest.raises(c.WrongId, match="expected module 4"):
        c.decode_reply(good, module_id=4)
    with pytest.raises(c.WrongId, match="not a reply id"):
        c.decode_reply(c.Frame(0x0C5, hexbytes("0A 3C")))
    with pytest.raises(c.WrongEcho, match="does not answer request 0A 27"):
        c.decode_reply(good, expect=c.GetParam(5, c.P_STATE))
    with pytest.raises(c.WrongEcho):
        c.decode_reply(c.ack_motion(5, c.FVEL_EXT, 0.0), expect=c.SetMotion(5, c.FCUR_EXT, 0.0))
    with pytest.raises(c.WrongDlc, match="DLC 6, got 5"):
        c.decode_reply(c.Frame(0x0A5, hexbytes("0A 3C 19 04 9E")))
    with pytest.raises(c.WrongDlc, match="extended motion ack needs DLC 8"):
        c.decode_reply(c.Frame(0x0A3, hexbytes("0B 11 00 00 00 3F 10")))
    with pytest.raises(c.BadPayload, match="not a finite"):
        c.decode_reply(c.Frame(0x0A3, hexbytes("0B 11 00 00 80 7F 10 00")))
    with pytest.raises(c.BadPayload, match="unknown reply command"):
        c.decode_reply(c.Frame(0x0A3, hexbytes("44 00")))


def test_encoder_refuses_bad_arguments():
    with pytest.raises(ValueError):
        c.reset(0)
    with pytest.raises(ValueError):
        c.set_motion(1, c.FVEL_EXT, math.nan)
    with pytest.raises(ValueError):
        c.set_motion(1, c.FSTEP_EXT, 0.1)
    with pytest.raises(ValueError):
        c.set_param(1, c.P_POSITION, 0.1)  # read-only


def test_can_message_input():
    msg = c.set_motion(3, c.FVEL_EXT, 0.1).to_message()
    assert msg.arbitration_id == 0x0E3 and not msg.is_extended_id and msg.dlc == 6
    assert c.decode_request(msg).module_id == 3
