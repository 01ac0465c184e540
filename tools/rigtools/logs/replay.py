"""rig replay LOG: publish a recorded log onto the bus (speed, channel regex,
start/end offsets, loop). It never puts ARM_COMMAND on a bus where a bridge is
alive unless --allow-commands is given. `--process NAME` runs a process
lock-step on the log's inputs instead (process_replay.py)."""
from __future__ import annotations

import hashlib
import re
import sys
import time
from collections import deque

import lcm

from rigcommon.config import channel, lcm_url
from rigcommon.netns import require_isolated

from ..orchestration import process_table
from ..messages import read_log

BRIDGE_PROBE_S = 1.5


def add_arguments(parser) -> None:
    parser.add_argument("log", help="LCM event log")
    parser.add_argument("-s", "--speed", type=float, default=1.0,
                        help="speed factor (2 = twice as fast; 0 = as fast as possible)")
    parser.add_argument("-c", "--channels", default=".*", help="channel regex (default: all)")
    parser.add_argument("--start", type=float, default=0.0, help="start offset, s from the first event")
    parser.add_argument("--end", type=float, help="end offset, s from the first event")
    parser.add_argument("--loop", action="store_true", help="play again from --start until stopped")
    parser.add_argument("--allow-commands", action="store_true",
                        help="publish ARM_COMMAND even when a bridge is alive on the bus")
    parser.add_argument("--lcm-url", help="bus to publish on (default: LCM_DEFAULT_URL or config)")
    parser.add_argument("--process", choices=process_table.replayable(),
                        help="process replay: run this process lock-step on the log and compare outputs")
    parser.add_argument("--rig", help="process replay: rig (default: from the log's ARM_STATUS size)")
    parser.add_argument("--law", help="process replay: controller law (default: from CONTROLLER_STATUS)")
    parser.add_argument("--model", help="process replay: KSOM model file for --law ksom")
    parser.add_argument("--tolerance", type=float, default=1e-9,
                        help="process replay: absolute/relative tolerance on float fields")


class BridgeWatch:
    """Knows whether an arm_bridge is alive on the bus: an ARM_STATUS that is
    not one this replay published itself (LCM loops our own messages back)."""

    def __init__(self, lc: lcm.LCM):
        self.last_seen = None
        self.own: deque[bytes] = deque(maxlen=4096)
        lc.subscribe(channel("status"), self._on_status)

    def published(self, data: bytes) -> None:
        self.own.append(hashlib.blake2b(data, digest_size=16).digest())

    def _on_status(self, _channel, data):
        if hashlib.blake2b(data, digest_size=16).digest() not in self.own:
            self.last_seen = time.monotonic()

    def alive(self) -> bool:
        return self.last_seen is not None and time.monotonic() - self.last_seen < BRIDGE_PROBE_S


def play(lc, log, pattern, speed, start, end, may_publish, pump, on_publish) -> tuple[int, int]:
    """One pass over the log; returns (published, withheld)."""
    published = withheld = 0
    first = None
    t_wall0 = t_log0 = None
    for event in read_log(log):
        first = event.timestamp if first is None else first
        offset = (event.timestamp - first) / 1e6
        if offset < start or not pattern.fullmatch(event.channel):
            continue
        if end is not None and offset > end:
            break
        if t_wall0 is None:
            t_wall0, t_log0 = time.monotonic(), event.timestamp
        if speed > 0:
            due = t_wall0 + (event.timestamp - t_log0) / 1e6 / speed
            while (wait := due - time.monotonic()) > 0:
                pump(min(wait, 0.05))
        if may_publish(event.channel):
            on_publish(event.channel, event.data)
            lc.publish(event.channel, event.data)
            published += 1
        else:
            withheld += 1
    return published, withheld


def run(args) -> int:
    if args.process:
        from .process_replay import run_process_replay
        return run_process_replay(args)
    url = lcm_url(args.lcm_url)
    if url.startswith("udpm://"):
        require_isolated("rig replay")
    lc = lcm.LCM(url)
    watch = BridgeWatch(lc)
    command_channel, status_channel = channel("command"), channel("status")
    pattern = re.compile(args.channels)

    def pump(seconds):
        lc.handle_timeout(max(1, int(seconds * 1000)))

    deadline = time.monotonic() + BRIDGE_PROBE_S
    while time.monotonic() < deadline:
        pump(deadline - time.monotonic())
    warned = []

    def may_publish(ch):
        if ch != command_channel or args.allow_commands or not watch.alive():
            return True
        if not warned:
            print(f"rig replay: an arm_bridge is alive on this bus: withholding {command_channel} "
                  "(use --allow-commands to publish it anyway, or -c to select channels)", file=sys.stderr)
            warned.append(True)
        return False

    total = held = 0
    try:
        while True:
            published, withheld = play(lc, args.log, pattern, args.speed, args.start, args.end, may_publish, pump,
                                       lambda ch, data: ch == status_channel and watch.published(data))
            total, held = total + published, held + withheld
            if not args.loop or published + withheld == 0:
                break
    except KeyboardInterrupt:
        pass
    print(f"rig replay: published {total} events" + (f", withheld {held} {command_channel}" if held else ""),
          file=sys.stderr)
    return 0
