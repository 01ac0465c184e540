"""PowerCubeDriver on python-can's in-process virtual bus (a real python-can backend; no network)."""
import itertools

import can

from arm_bridge.driver import PowerCubeDriver
from powercube import codec as c

_channels = itertools.count()
FOREIGN_ID = 0x123      # neither a host nor a reply id (powercube.ids): another node on the bus


def test_drain_reads_the_replies_queued_behind_frames_that_are_not_replies():
    channel = f"driver-drain-{next(_channels)}"
    host, other = can.Bus(interface="virtual", channel=channel), can.Bus(interface="virtual", channel=channel)
    try:
        driver = PowerCubeDriver(host)
        # two requests time out: their replies, when they come, are late ones
        assert driver.exchange([c.get_param(1, c.P_STATE), c.get_param(2, c.P_STATE)], 0.0) == [None, None]
        other.send(can.Message(arbitration_id=FOREIGN_ID, data=b"\x01", is_extended_id=False))
        other.send(c.ack_get(1, c.P_STATE, 0).to_message())
        other.send(can.Message(arbitration_id=FOREIGN_ID, data=b"\x02", is_extended_id=False))
        other.send(c.ack_get(2, c.P_STATE, 0).to_message())
        driver.drain()
        # before drain() skipped non-replies it stopped at the first foreign frame:
        # both replies stayed queued, to be taken as the next exchange's acks
        assert [reply.module_id for reply, _ in driver.take_late()] == [1, 2]
        assert driver.foreign == 2 and driver.late_replies == 2
        assert host.recv(timeout=0.0) is None
    finally:
        host.shutdown()
        other.shutdown()
