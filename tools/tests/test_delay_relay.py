"""The delay relay counts a message's delay from the kernel's receive stamp of
its frame, so a relay that reads late does not add its lateness to the link's
delay (the 5 ms delay fault). A real AF_PACKET socket on the private
namespace's loopback; and only the LCM group from other hosts reaches it (its
socket filter)."""
import socket
import time

from rigcommon.socket_filter import attach
from rigtools.orchestration.delay_relay import ETH_P_IP, PACKET_OUTGOING, SO_TIMESTAMPNS, group_filter, read_lateness


def test_the_kernel_stamp_tells_how_late_the_relay_read_a_frame():
    raw = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(ETH_P_IP))
    raw.bind(("lo", 0))
    raw.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
    out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    # The kernel turns receive stamps on for the machine a moment after the first
    # socket asks (deferred work); until then a frame is stamped when it is read.
    time.sleep(0.2)
    try:
        before = time.time()
        out.sendto(b"stamped", ("127.0.0.1", 9))
        sent = time.time()
        time.sleep(0.05)
        raw.settimeout(5)
        while True:                      # loopback shows each frame twice: outgoing and incoming
            frame, ancillary, _, addr = raw.recvmsg(1 << 16, socket.CMSG_SPACE(16))
            if frame.endswith(b"stamped") and addr[2] != PACKET_OUTGOING:
                break
        read = time.time()
        late = read_lateness(ancillary, read)
        # the kernel stamped the frame inside sendto; it was read after a 50 ms sleep
        assert read - sent <= late <= read - before
        assert late >= 0.05
        assert read_lateness([], read) == 0.0          # no stamp: nothing to correct
    finally:
        raw.close()
        out.close()


def test_only_the_lcm_group_from_other_hosts_reaches_the_relay():
    group, own, other = "127.0.0.1", "127.0.0.3", "127.0.0.2"
    raw = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(ETH_P_IP))
    attach(raw, group_filter(socket.inet_aton(group), socket.inet_aton(own)))
    raw.bind(("lo", 0))
    senders = {name: socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for name in (other, own)}
    try:
        for address, sender in senders.items():
            sender.bind((address, 0))
        senders[other].sendto(b"to-the-group", (group, 9))
        senders[other].sendto(b"to-elsewhere", ("127.0.0.4", 9))
        senders[own].sendto(b"from-this-host", (group, 9))
        raw.settimeout(0.5)
        seen = set()
        try:
            while True:
                seen.add(raw.recv(1 << 16)[14 + 20 + 8:])
        except TimeoutError:
            pass
        assert seen == {b"to-the-group"}
    finally:
        raw.close()
        for sender in senders.values():
            sender.close()
