"""The fault tests' LCM client and LCM flood.

`Monitor` is a `rig_processes.Bus` that never trusts what it hears (the
floods come back to the test's own socket): undecodable messages are
counted, not raised. It keeps every process's latest PROCESS_STATUS and a
count of every channel it decodes.

`flood` publishes malformed payloads in chunks, each followed by a valid
"sentinel" message whose effect the test can see quickly (a status field,
an output message). At most `window` chunks are unacknowledged, so at most
window·(chunk+1) messages ever wait in the receiver's LCM subscription
queue (liblcm drops the newest beyond its capacity, unseen): the counts
can then be compared exactly.
"""
from __future__ import annotations

import time
from collections import Counter

import lcm

import rig
from rigcommon.config import lcm_url

# One LCM port per group of processes a test module starts, so that nothing
# one module's processes publish reaches another's (and the rig's default
# port stays free).
def url(port: int) -> str:
    return f"udpm://239.255.76.67:{port}?ttl=0&recv_buf_size=2097152"
from rig_processes import spin
from rigcommon.lcm_decode import Undecodable, decode

TYPES = {"ARM_STATUS": rig.joint_status_t, "VISION_FEATURES": rig.vision_features_t,
         "SIM_TRUTH": rig.sim_truth_t, "PROCESS_STATUS": rig.process_status_t,
         "CONTROLLER_STATUS": rig.controller_status_t, "ARM_COMMAND": rig.joint_command_t}


class Monitor:
    def __init__(self, url: str | None = None):
        self.url = url or lcm_url()
        self.lc = lcm.LCM(self.url)
        self.latest: dict[str, object] = {}
        self.count: Counter[str] = Counter()
        self.undecodable: Counter[str] = Counter()
        self.status: dict[str, rig.process_status_t] = {}     # process name -> latest PROCESS_STATUS
        self.running: dict[str, int] = {}
        self.watchers = []                                     # callables (channel, msg)
        self.subs = {}
        for ch in TYPES:
            self.listen(ch)

    def listen(self, ch: str, on: bool = True) -> None:
        """Start or stop decoding channel `ch` (a flood this test sends need not be read back)."""
        if on and ch not in self.subs:
            cls = TYPES[ch]
            self.subs[ch] = self.lc.subscribe(ch, lambda c, data, cls=cls: self._on(c, cls, data))
            self.subs[ch].set_queue_capacity(100000)
        elif not on and ch in self.subs:
            self.lc.unsubscribe(self.subs.pop(ch))

    def _on(self, ch, cls, data):
        try:
            msg = decode(cls, data)
        except Undecodable:
            self.undecodable[ch] += 1
            return
        self.latest[ch] = msg
        self.count[ch] += 1
        if ch == "PROCESS_STATUS":
            self.status[msg.name] = msg
            if msg.state == rig.process_status_t.RUNNING:
                self.running[msg.name] = msg.pid
        for watch in self.watchers:
            watch(ch, msg)

    def spin(self, seconds, until=None):
        return spin(self.lc, seconds, until, step_ms=5)

    def publish(self, channel: str, msg_or_bytes) -> None:
        data = msg_or_bytes if isinstance(msg_or_bytes, (bytes, bytearray)) else msg_or_bytes.encode()
        self.lc.publish(channel, data)

    def counters(self, process: str) -> dict[str, int]:
        s = self.status[process]
        return dict(zip(s.counter_name, s.counter_value))

    def fresh_status(self, process: str, timeout: float = 10.0, required: bool = True):
        """A PROCESS_STATUS of `process` published after this call (its counters are current);
        None if none came and not `required`."""
        since = int(time.time() * 1e6)
        if self.spin(timeout, until=lambda: process in self.status and self.status[process].utime > since):
            return self.status[process]
        assert not required, f"no PROCESS_STATUS from {process} within {timeout} s"
        return None


def flood(mon: Monitor, channel: str, payloads: list[bytes], sentinel, acked, chunk: int, window: int = 2,
          timeout_s: float = 30.0) -> dict:
    """Publish `payloads` on `channel`; after each chunk `sentinel(i) -> (channel, bytes)`;
    `acked(i)` tells whether sentinel i has been handled. Stops when a sentinel is not
    answered within `timeout_s`. Returns sent, sentinels (sent), answered, seconds."""
    t0 = time.monotonic()
    publish = mon.lc.publish
    sent = i = answered = 0

    def wait_for(k) -> bool:
        deadline = time.monotonic() + timeout_s
        while not acked(k):
            mon.lc.handle_timeout(2)
            if time.monotonic() > deadline:
                return False
        return True

    while sent < len(payloads):
        for data in payloads[sent:sent + chunk]:
            publish(channel, data)
        sent += len(payloads[sent:sent + chunk])
        assert not acked(i), f"sentinel {i} on {channel} acknowledged before it was sent: no pacing"
        publish(*sentinel(i))
        i += 1
        if i - window >= 0:
            if not wait_for(i - window):
                break
            answered = i - window + 1
    else:
        for k in range(max(0, i - window), i):
            if not wait_for(k):
                break
            answered = k + 1
    return {"sent": sent, "sentinels": i, "answered": answered, "seconds": time.monotonic() - t0}
