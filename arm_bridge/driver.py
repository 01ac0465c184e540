"""The PowerCube host side on a python-can bus: request/reply matching,
startup (find, reset, home, check limits) and the per-cycle exchange.

Every frame sent and received goes to `on_frame(direction, can.Message)`
(CAN_TRAFFIC mirror, CAN log). Host ids are skipped (udp_multicast returns
our own frames, unless the bus was opened with their echoes dropped in the
kernel, as arm_bridge does), reply ids are read, any other id is counted as
foreign (and mirrored); powercube.ids says which id is which.

Every reply frame read ends up in exactly one place: the reply to a
request of this exchange, a late reply to a request that timed out
(`late`), or it is counted and dropped: malformed (`decode_errors` by
class), from a module that is not ours (`unknown_module`), or well-formed
but answering nothing we asked (`unsolicited`: wrong echo, duplicate).
A malformed frame never takes the place of the reply it pretends to be.
"""
from __future__ import annotations

import math
import time
from collections import Counter
from dataclasses import dataclass

import can

from powercube import codec as c
from powercube import ids

TX, RX = 1, 2
MAX_OVERDUE = 256                  # timed-out requests remembered for their late replies
MAX_LATE = 64                      # late replies kept for the caller between two take_late()
DRAIN_MAX_FRAMES = 1000            # per drain(); 1 Mbit/s carries ~9 frames per 1 ms cycle
HOMING_POLL_S = 0.01               # state word read this often while the modules home


class StartupError(RuntimeError):
    """The modules on the bus are not the ones the config describes."""


@dataclass
class ModuleInfo:
    module_id: int
    name: str
    version: int = 0
    serial: int = 0
    state: int = 0
    limits: dict | None = None


class PowerCubeDriver:
    def __init__(self, bus: can.BusABC, clock=time.monotonic, on_frame=None, wall_clock=time.time):
        """`clock` (monotonic s) times the waits; `wall_clock` (epoch s) stamps the frames
        sent, as python-can stamps the frames received."""
        self.bus = bus
        self.clock, self.wall_clock = clock, wall_clock
        self.on_frame = on_frame
        self.sent = 0
        self.received = 0
        self.timeouts = 0
        self.stray = 0                 # reply frames nobody was waiting for at the time
        self.late: list[tuple[c.Reply, float]] = []  # late replies and their arrival times, for the caller
        self.arrival: list[float] = []  # socket arrival time (epoch s) of each reply of the last exchange
        self.late_replies = 0          # of the strays: answers to requests that had timed out
        self.unsolicited = 0           # well-formed replies to nothing asked (wrong echo, duplicate)
        self.unknown_module = 0        # replies from module ids that are not ours
        self.foreign = 0               # frames with ids that are neither host nor reply ids
        self.decode_errors: Counter[str] = Counter()
        self.last_decode_error = ""
        self.module_ids: set[int] | None = None   # ours, once startup() knows them
        self._overdue: dict[tuple[int, bytes], int] = {}   # timed-out request key -> count

    # ------------------------------------------------------------ frames
    def send(self, frame: c.Frame) -> None:
        msg = frame.to_message(timestamp=self.wall_clock())
        msg.is_rx = False
        self.bus.send(msg)
        self.sent += 1
        if self.on_frame:
            self.on_frame(TX, msg)

    def _is_reply(self, msg: can.Message) -> bool:
        """Count (and mirror) one frame read; True for a reply frame, False for a frame skipped."""
        if ids.is_reply_id(msg.arbitration_id):
            self.received += 1
            if self.on_frame:
                self.on_frame(RX, msg)
            return True
        if not ids.is_host_id(msg.arbitration_id) or msg.is_error_frame or msg.is_remote_frame:
            self.foreign += 1
            if self.on_frame:
                self.on_frame(RX, msg)
        return False

    def receive(self, timeout: float) -> can.Message | None:
        """Next reply frame within `timeout` s (own echoes and other ids skipped)."""
        end = self.clock() + timeout
        while True:
            msg = self.bus.recv(timeout=max(0.0, end - self.clock()))
            if msg is None:
                return None
            if self._is_reply(msg):
                return msg
            if self.clock() >= end:
                return None

    def exchange(self, frames: list[c.Frame], timeout: float) -> list[c.Reply | None]:
        """Send `frames`, collect one matching reply for each (None: timed out)."""
        requests = [c.decode_request(f) for f in frames]
        waiting: dict[tuple, list[int]] = {}
        for k, req in enumerate(requests):
            if req.module_id is not None:   # broadcasts have no reply
                waiting.setdefault(c.reply_for(req), []).append(k)
        replies: list[c.Reply | None] = [None] * len(frames)
        self.arrival = [math.nan] * len(frames)
        for f in frames:
            self.send(f)
        end = self.clock() + timeout
        while waiting:
            msg = self.receive(max(0.0, end - self.clock()))
            if msg is None:
                break
            key = next((k for k in c.reply_keys(msg) if k in waiting), None)
            if key is None:
                self._stray(msg)
                continue
            k = waiting[key][0]
            try:
                replies[k] = c.decode_reply(msg, expect=requests[k])
            except c.DecodeError as exc:   # keep waiting for the real reply
                self._decode_error(exc)
                continue
            self.arrival[k] = msg.timestamp
            waiting[key].pop(0)
            if not waiting[key]:
                del waiting[key]
        for key, ks in waiting.items():
            self.timeouts += len(ks)
            self._overdue[key] = self._overdue.get(key, 0) + len(ks)
        while len(self._overdue) > MAX_OVERDUE:
            del self._overdue[next(iter(self._overdue))]
        return replies

    def _decode_error(self, exc: c.DecodeError) -> None:
        self.decode_errors[type(exc).__name__] += 1
        self.last_decode_error = str(exc)

    def _stray(self, msg) -> None:
        """A reply frame no request of the current exchange matches."""
        self.stray += 1
        try:
            reply = c.decode_reply(msg)
        except c.DecodeError as exc:
            self._decode_error(exc)
            return
        if self.module_ids is not None and reply.module_id not in self.module_ids:
            self.unknown_module += 1
            return
        for key in c.reply_keys(msg):
            if self._overdue.get(key):
                self._overdue[key] -= 1
                if not self._overdue[key]:
                    del self._overdue[key]
                self.late_replies += 1
                self.late.append((reply, msg.timestamp))
                del self.late[:-MAX_LATE]
                return
        self.unsolicited += 1

    def take_late(self) -> list[tuple[c.Reply, float]]:
        late, self.late = self.late, []
        return late

    def request(self, frame: c.Frame, timeout: float, retries: int = 1) -> c.Reply | None:
        for _ in range(max(1, retries)):
            reply = self.exchange([frame], timeout)[0]
            if reply is not None:
                return reply
        return None

    def drain(self) -> None:
        """Read every frame queued now, without waiting: the replies among them are late
        ones (`late`). A frame that is not a reply (another node's, an error frame, an
        unfiltered echo) is skipped, not the end: replies left queued behind it would
        be matched as the next exchange's acks, cycle after cycle (a backlog that never
        shrank, positions 100-200 ms old, in the bridge harness before its echo filter).
        At most DRAIN_MAX_FRAMES, so a flooded bus cannot hold the cycle."""
        for _ in range(DRAIN_MAX_FRAMES):
            msg = self.bus.recv(timeout=0.0)
            if msg is None:
                return
            if self._is_reply(msg):
                self._stray(msg)

    # ------------------------------------------------------------ startup
    def startup(self, joints, settings, log=print) -> list[ModuleInfo]:
        """Find every configured module, reset it, home it if needed, check its limits."""
        t, r = settings.startup_timeout_s, settings.startup_retries
        self.module_ids = {j.module_id for j in joints}
        infos = []
        for j in joints:
            mid = j.module_id
            query = c.get_param(mid, c.P_VERSION)
            version = self.request(query, t, r)
            if version is None:
                raise StartupError(
                    f"module {mid} ({j.name}) did not answer the firmware version query "
                    f"(0x{query.hex()}) within {t} s x {r}: is the arm (or sim_arm) "
                    "running on this CAN bus, with the configured module ids?")
            info = ModuleInfo(mid, j.name, version=version.value)
            serial = self.request(c.get_param(mid, c.P_SERIAL), t, r)
            info.serial = serial.value if serial is not None else 0
            if self.request(c.reset(mid), t, r) is None:
                raise StartupError(f"module {mid} ({j.name}) did not acknowledge Reset")
            infos.append(info)
        for info, j in zip(infos, joints):
            info.state = self._state(info.module_id, t, r)
            if not info.state & c.ST_HOME_OK:
                log(f"homing module {info.module_id} ({j.name})")
                if self.request(c.home(info.module_id), t, r) is None:
                    raise StartupError(f"module {info.module_id} ({j.name}) did not acknowledge Home")
        end = self.clock() + settings.homing_timeout_s
        for info, j in zip(infos, joints):
            while True:
                info.state = self._state(info.module_id, t, r)
                if info.state & c.ST_HOME_OK and not info.state & c.ST_MOTION:
                    break
                if info.state & (c.ST_ERROR | c.ST_HALTED):
                    raise StartupError(f"module {info.module_id} ({j.name}) failed homing: "
                                       f"state {c.describe_state(info.state)}")
                if self.clock() > end:
                    raise StartupError(f"module {info.module_id} ({j.name}) not homed after "
                                       f"{settings.homing_timeout_s} s: state {c.describe_state(info.state)}")
                time.sleep(HOMING_POLL_S)
        for info, j in zip(infos, joints):
            info.limits = self._check_limits(info.module_id, j, settings, t, r)
        return infos

    def _state(self, mid: int, t: float, r: int) -> int:
        reply = self.request(c.get_param(mid, c.P_STATE), t, r)
        if reply is None:
            raise StartupError(f"module {mid} did not answer the state word query (0x{c.P_STATE:02X})")
        return reply.value

    def _check_limits(self, mid: int, j, settings, t: float, r: int) -> dict:
        expected = {c.P_MIN_POS: j.min, c.P_MAX_POS: j.max, c.P_MAX_VEL: j.max_velocity,
                    c.P_MAX_ACC: j.max_acceleration, c.P_MAX_CUR: j.max_current}
        got = {}
        problems = []
        for pid, want in expected.items():
            reply = self.request(c.get_param(mid, pid), t, r)
            if reply is None:
                raise StartupError(f"module {mid} ({j.name}) did not answer parameter 0x{pid:02X}")
            got[c.PARAMS[pid][0]] = reply.value
            # the module may be stricter than the config, never looser
            if pid == c.P_MIN_POS:
                bad = reply.value < want - settings.limit_check_tolerance
            else:
                bad = reply.value > want + settings.limit_check_tolerance
            if bad:
                problems.append(f"{c.PARAMS[pid][0]} {reply.value:.6g} (config {want:.6g})")
        if problems:
            raise StartupError(f"module {mid} ({j.name}) limits are looser than config/rigs: "
                               + ", ".join(problems) + "; fix the module parameters or the config")
        return got
