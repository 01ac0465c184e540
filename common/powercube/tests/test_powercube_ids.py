"""The id ranges of powercube-protocol.md §2 over every 11-bit id, and the
echo by which a reply is matched to its request (§7)."""
import pytest

from powercube import codec as c
from powercube import ids
from powercube.ids import IdKind


def test_every_standard_id_is_in_exactly_the_range_of_the_protocol():
    want = {IdKind.SET: range(0x0E1, 0x100), IdKind.GET: range(0x0C1, 0x0E0),
            IdKind.REPLY: range(0x0A1, 0x0C0), IdKind.BROADCAST: range(0x100, 0x101)}
    for fid in ids.STANDARD_IDS:
        kind = next((k for k, r in want.items() if fid in r), IdKind.FOREIGN)
        assert ids.kind_of(fid) is kind, hex(fid)
        assert ids.is_host_id(fid) == (kind in (IdKind.SET, IdKind.GET, IdKind.BROADCAST))
        assert ids.is_reply_id(fid) == (kind is IdKind.REPLY)
        assert ids.is_foreign_id(fid) == (kind is IdKind.FOREIGN)
        mid = ids.module_of(fid)
        assert (mid is None) == (kind in (IdKind.BROADCAST, IdKind.FOREIGN))
        if mid is not None:
            assert fid == {IdKind.SET: ids.set_id, IdKind.GET: ids.get_id, IdKind.REPLY: ids.reply_id}[kind](mid)


def test_ids_of_a_module():
    assert (ids.set_id(3), ids.get_id(3), ids.reply_id(3)) == (0x0E3, 0x0C3, 0x0A3)
    assert (ids.set_id(31), ids.get_id(1), ids.reply_id(31)) == (0x0FF, 0x0C1, 0x0BF)
    for bad in (0, 32, -1):
        with pytest.raises(ValueError, match="outside 1..31"):
            ids.set_id(bad)


def test_a_module_reads_its_own_ids_and_the_broadcast():
    assert [fid for fid in ids.STANDARD_IDS if ids.addressed_to(fid, 5)] == [0x0C5, 0x0E5, 0x100]


def test_spans_as_text():
    assert ids.HOST_IDS == "0x0C1..0x0DF, 0x0E1..0x0FF, 0x100"
    assert ids.REPLY_IDS == "0x0A1..0x0BF"


@pytest.mark.parametrize("request_frame, reply", [
    (c.reset(4), c.ack_command(4, c.CMD_RESET)),
    (c.get_param(5, c.P_POSITION), c.ack_get(5, c.P_POSITION, -1.2345)),
    (c.set_param(2, c.P_MAX_VEL, 1.0), c.ack_set(2, c.P_MAX_VEL)),
    (c.set_motion(3, c.FVEL_EXT, 0.1), c.ack_motion(3, c.FVEL_EXT, 0.5, c.SS_MOTION, 0)),
    (c.set_motion(3, c.FVEL, 0.1), c.ack_motion(3, c.FVEL)),
])
def test_a_reply_is_matched_by_its_echo(request_frame, reply):
    req = c.decode_request(request_frame)
    key = c.reply_for(req)
    assert key in c.reply_keys(reply) and c.answers(reply, req) and c.answers(reply.to_message(), req)
    c.decode_reply(reply, expect=req)
    other = c.decode_request(c.get_param(req.module_id, c.P_STATE))
    assert c.reply_for(other) not in c.reply_keys(reply) and not c.answers(reply, other)
    with pytest.raises(c.WrongEcho):
        c.decode_reply(reply, expect=other)
