"""The echo filter on real udp_multicast sockets (inside tools/isolate): a bus
that declares the ids it sends gets none of them back, from itself or anyone,
and every other frame exactly as python-can delivers it without the filter."""
import can
import pytest

from powercube import echo_filter, ids
from powercube.canbus import enlarge_receive_buffer, open_bus

GROUP = "239.74.163.9"
PORT = 43117


def udp_bus():
    bus = can.Bus(interface="udp_multicast", channel=GROUP, port=PORT, fd=False)
    enlarge_receive_buffer(bus)
    return bus


def drain(bus) -> list[tuple]:
    got = []
    while (m := bus.recv(0.3)) is not None:
        got.append((m.arbitration_id, m.is_extended_id, m.is_remote_frame, m.is_error_frame, bytes(m.data)))
    return got


# (id, extended, remote, error): one frame of every kind the filter must tell apart
FRAMES = [(0x0E1, False, False, False), (0x0FF, False, False, False), (0x0C1, False, False, False),
          (0x0DF, False, False, False), (ids.ID_ALL, False, False, False), (0x0A1, False, False, False),
          (0x0BF, False, False, False), (0x0E0, False, False, False), (0x0C0, False, False, False),
          (0x101, False, False, False), (0x005, False, False, False), (0x7FF, False, False, False),
          (0x0E1, True, False, False), (0x0E1, False, True, False), (0x0E1, False, False, True),
          (0x1E1, True, False, False)]


def send_all(bus, frames):
    for aid, ext, rem, err in frames:
        bus.send(can.Message(arbitration_id=aid, is_extended_id=ext, is_remote_frame=rem,
                             is_error_frame=err, data=b"" if rem else bytes([aid & 0xFF, 7])))


@pytest.mark.parametrize("own", [ids.host_ids(), ids.reply_ids()], ids=["host side", "module side"])
def test_only_standard_data_frames_on_own_ids_are_dropped(own):
    plain, filtered, sender = udp_bus(), udp_bus(), udp_bus()
    try:
        assert echo_filter.attach(filtered, own)
        send_all(sender, FRAMES)
        send_all(filtered, FRAMES[:3] + FRAMES[5:6])        # its own frames come back too, unfiltered
        everything = drain(plain)
        kept = drain(filtered)
    finally:
        for b in (plain, filtered, sender):
            b.shutdown()
    dropped = set(own)

    def survives(f):
        aid, ext, rem, err, _ = f
        return ext or rem or err or aid not in dropped
    assert len(everything) == len(FRAMES) + 4
    assert kept == [f for f in everything if survives(f)]
    assert len(kept) < len(everything)                     # the filter did drop something


def test_open_bus_filters_only_when_told_the_own_ids():
    plain = open_bus("test", "udp_multicast", GROUP)
    host = open_bus("test", "udp_multicast", GROUP, own_ids=ids.host_ids())
    try:
        host.send(can.Message(arbitration_id=ids.set_id(1), is_extended_id=False, data=b"\x00"))
        host.send(can.Message(arbitration_id=ids.reply_id(1), is_extended_id=False, data=b"\x00"))
        assert [m[0] for m in drain(host)] == [ids.reply_id(1)]
        assert [m[0] for m in drain(plain)] == [ids.set_id(1), ids.reply_id(1)]
    finally:
        plain.shutdown()
        host.shutdown()


def test_program_rejects_ids_it_cannot_read():
    with pytest.raises(ValueError):
        echo_filter.program([0x05])        # packed as a msgpack fixint: not read by the filter
    with pytest.raises(ValueError):
        echo_filter.program([])


def test_other_interfaces_are_left_alone():
    bus = can.Bus(interface="virtual", channel="echo-filter-test")
    try:
        assert echo_filter.attach(bus, ids.host_ids()) is False
    finally:
        bus.shutdown()


def test_id_lists_cover_their_kinds():
    assert all(ids.is_host_id(i) for i in ids.host_ids()) and len(ids.host_ids()) == 63
    assert all(ids.is_reply_id(i) for i in ids.reply_ids()) and len(ids.reply_ids()) == 31
