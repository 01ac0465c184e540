"""Delays the LCM traffic one host of the distributed rig receives from the
others: 5 ± 5 ms on every link, without sch_netem (this kernel has none).

Runs inside a host's namespace (rigtools.orchestration.hosts.Hosts.delay_incoming starts
it). An nftables rule drops the LCM packets arriving from other hosts at the
input hook; this relay reads the same packets from an AF_PACKET socket on the
host's link (which sees them before netfilter), holds each for a delay drawn
uniformly from [mean − jitter, mean + jitter] counted from the kernel's
receive stamp, and delivers it to the host's own sockets (multicast TTL 0,
loopback on). Its stats give the delay it applied and its own lateness:
reading a frame after the kernel stamped it, and sending after it was due.
As with netem's jitter, small messages may overtake each other; the fragments of a large LCM message
(LC03: camera frames) share their first fragment's delay and never overtake
an earlier large message of the same sender, because LCM reassembles one
fragmented message per sender at a time. The links' MTU is raised so that
one LCM datagram is one frame.

    python -m rigtools.orchestration.delay_relay --iface rig-eth0 --own 10.77.0.2 --delay-ms 5 --jitter-ms 5
"""
from __future__ import annotations

import argparse
import heapq
import json
import random
import select
import signal
import socket
import struct
import sys
import time

from rigcommon.socket_filter import ACCEPT, DROP, JEQ_K, LD_B_ABS, LD_H_ABS, LD_W_ABS, RET_K, attach

ETH_P_IP = 0x0800
PACKET_OUTGOING = 4
SO_TIMESTAMPNS = 35        # Linux's value (SCM_TIMESTAMPNS too); Python's socket module does not name it


def group_filter(group: bytes, own: bytes) -> list[tuple[int, int, int, int]]:
    """Classic BPF on the Ethernet frame: only IPv4 UDP to `group` from another host
    reaches the relay, which otherwise reads every IPv4 frame on the link in Python at
    FIFO priority (the FIFO load is what a slow host runs short of)."""
    return [(LD_H_ABS, 0, 0, 12), (JEQ_K, 0, 7, ETH_P_IP),                            # ethertype
            (LD_B_ABS, 0, 0, 14 + 9), (JEQ_K, 0, 5, socket.IPPROTO_UDP),              # protocol
            (LD_W_ABS, 0, 0, 14 + 16), (JEQ_K, 0, 3, int.from_bytes(group, "big")),   # destination
            (LD_W_ABS, 0, 0, 14 + 12), (JEQ_K, 1, 0, int.from_bytes(own, "big")),     # source: not this host
            (RET_K, 0, 0, ACCEPT), (RET_K, 0, 0, DROP)]


def read_lateness(ancillary, wall_now: float) -> float:
    """How long ago the kernel saw the frame on the link (its SO_TIMESTAMPNS
    stamp, CLOCK_REALTIME), in s: the link's delay counts from there, so a
    relay woken late does not add its own lateness to every message."""
    for level, kind, data in ancillary:
        if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and len(data) >= 16:
            sec, nsec = struct.unpack_from("@qq", data)
            return min(max(0.0, wall_now - (sec + 1e-9 * nsec)), 1.0)
    return 0.0


def percentiles_ms(name: str, seconds: list) -> dict:
    seconds = sorted(seconds)
    pick = (lambda q: 1e3 * seconds[min(len(seconds) - 1, int(q * len(seconds)))]) if seconds else (lambda q: None)
    return {f"{name}_ms_p50": pick(0.5), f"{name}_ms_p99": pick(0.99), f"{name}_ms_max": pick(1.0)}


def parse_args(argv=None):
    p = argparse.ArgumentParser(prog="delay_relay", description=__doc__.split("\n\n")[0])
    p.add_argument("--iface", required=True)
    p.add_argument("--own", required=True, help="this host's address (its own packets are not delayed)")
    p.add_argument("--group", default="239.255.76.67")
    p.add_argument("--delay-ms", type=float, default=5.0)
    p.add_argument("--jitter-ms", type=float, default=5.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--stats", help="write relayed count and delay percentiles here (JSON) at exit")
    return p.parse_args(argv)


def udp_to_group(frame: bytes, group: bytes, own: bytes):
    """(sender, dst port, payload) of an IPv4 UDP datagram to `group` from another host, else None."""
    if len(frame) < 14 + 20 + 8 or struct.unpack_from("!H", frame, 12)[0] != ETH_P_IP:
        return None
    ip = frame[14:]
    ihl = (ip[0] & 0x0F) * 4
    if ip[9] != socket.IPPROTO_UDP or ip[16:20] != group or ip[12:16] == own:
        return None
    if struct.unpack_from("!H", ip, 6)[0] & 0x3FFF:       # a fragment: the MTU should prevent it
        return "fragment"
    total = struct.unpack_from("!H", ip, 2)[0]
    sport, port = struct.unpack_from("!HH", ip, ihl)
    return (bytes(ip[12:16]), sport), port, bytes(ip[ihl + 8:total])


class Delays:
    """Due times: U(lo, hi) per message; a large message's fragments go together, in order."""

    def __init__(self, lo: float, hi: float, seed: int):
        self.lo, self.hi, self.rng = lo, hi, random.Random(seed)
        self.large: dict = {}             # sender -> (seqno, due) of its latest fragmented message

    def due(self, now: float, sender, payload: bytes) -> float:
        mine = now + self.rng.uniform(self.lo, self.hi)
        if payload[:4] != b"LC03" or len(payload) < 20:
            return mine
        seqno, fragment = struct.unpack_from("!I", payload, 4)[0], struct.unpack_from("!H", payload, 16)[0]
        last = self.large.get(sender)
        if last is not None and last[0] == seqno and fragment:
            return last[1]
        due = max(mine, last[1]) if last is not None else mine
        self.large[sender] = (seqno, due)
        return due


def main(argv=None) -> int:
    args = parse_args(argv)
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    group, own = socket.inet_aton(args.group), socket.inet_aton(args.own)
    raw = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(ETH_P_IP))
    attach(raw, group_filter(group, own))
    raw.bind((args.iface, 0))
    raw.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)
    raw.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
    out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    out.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton(args.own))
    out.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 0)     # this host only
    out.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
    out.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 8 << 20)
    delays_of = Delays(max(0.0, args.delay_ms - args.jitter_ms) / 1e3, (args.delay_ms + args.jitter_ms) / 1e3,
                       args.seed)
    due: list = []
    n, delays, read_late, send_late, fragments = 0, [], [], [], 0
    print(f"delay_relay: {args.iface} ({args.own}): {args.delay_ms} ± {args.jitter_ms} ms", flush=True)
    while not stop:
        timeout = max(0.0, due[0][0] - time.monotonic()) if due else 0.2
        try:
            readable = select.select([raw], [], [], timeout)[0]
        except InterruptedError:
            continue
        while readable:
            try:
                frame, ancillary, _, addr = raw.recvmsg(1 << 17, socket.CMSG_SPACE(16), socket.MSG_DONTWAIT)
            except BlockingIOError:
                break
            if addr[2] == PACKET_OUTGOING:
                continue
            got = udp_to_group(frame, group, own)
            if got == "fragment":
                fragments += 1
            elif got is not None:
                sender, port, payload = got
                now = time.monotonic()
                late = read_lateness(ancillary, time.time())
                read_late.append(late)
                arrived = now - late
                heapq.heappush(due, (delays_of.due(arrived, sender, payload), n, arrived, (port, payload)))
                n += 1
        now = time.monotonic()
        while due and due[0][0] <= now:
            due_at, _, arrived, (port, payload) = heapq.heappop(due)
            out.sendto(payload, (args.group, port))
            sent = time.monotonic()
            delays.append(sent - arrived)
            send_late.append(sent - due_at)
    if args.stats:
        with open(args.stats, "w") as f:
            json.dump({"relayed": len(delays), "fragments_dropped": fragments,
                       **percentiles_ms("delay", delays), **percentiles_ms("read_late", read_late),
                       **percentiles_ms("send_late", send_late)}, f)
    return 0


if __name__ == "__main__":
    sys.exit(main())
