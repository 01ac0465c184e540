"""The PowerCube host side on a python-can bus: request/reply matching,
startup (find, reset, home, check limits) and the per-cycle exchange.

Every frame sent and received goes to `on_frame(direction, can.Message)`
(CAN_TRAFFIC mirror, CAN log). udp_multicast returns our own frames: only
reply ids 0x0A1..0x0BF are read.
"""
from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass

import can

from . import codec as c

TX, RX = 1, 2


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
    def __init__(self, bus: can.BusABC, clock=time.monotonic, on_frame=None):
        self.bus = bus
        self.clock = clock
        self.on_frame = on_frame
        self.sent = 0
        self.received = 0
        self.timeouts = 0
        self.stray = 0                 # replies nobody waited for (late, duplicate)
        self.late: list[c.Reply] = []  # those replies, decoded, for the caller to use
        self.decode_errors: Counter[str] = Counter()
        self.last_decode_error = ""

    # ------------------------------------------------------------ frames
    def send(self, frame: c.Frame) -> None:
        msg = frame.to_message(timestamp=time.time())
        msg.is_rx = False
        self.bus.send(msg)
        self.sent += 1
        if self.on_frame:
            self.on_frame(TX, msg)

    def receive(self, timeout: float) -> can.Message | None:
        """Next reply frame within `timeout` s (own echoes and other ids skipped)."""
        end = self.clock() + timeout
        while True:
            msg = self.bus.recv(timeout=max(0.0, end - self.clock()))
            if msg is None:
                return None
            if c.ID_ACK + c.MIN_MODULE <= msg.arbitration_id <= c.ID_ACK + c.MAX_MODULE:
                self.received += 1
                if self.on_frame:
                    self.on_frame(RX, msg)
                return msg
            if self.clock() >= end:
                return None

    def exchange(self, frames: list[c.Frame], timeout: float) -> list[c.Reply | None]:
        """Send `frames`, collect one matching reply for each (None: timed out)."""
        requests = [c.decode_request(f) for f in frames]
        waiting: dict[tuple, list[int]] = {}
        for k, req in enumerate(requests):
            if req.module_id is not None:   # broadcasts have no reply
                waiting.setdefault(self._key(req), []).append(k)
        replies: list[c.Reply | None] = [None] * len(frames)
        for f in frames:
            self.send(f)
        end = self.clock() + timeout
        while waiting:
            msg = self.receive(max(0.0, end - self.clock()))
            if msg is None:
                break
            data = bytes(msg.data)
            key = None
            for n in (2, 1):
                if (msg.arbitration_id, data[:n]) in waiting:
                    key = (msg.arbitration_id, data[:n])
                    break
            if key is None:
                self._stray(msg)
                continue
            k = waiting[key].pop(0)
            if not waiting[key]:
                del waiting[key]
            try:
                replies[k] = c.decode_reply(msg, expect=requests[k])
            except c.DecodeError as exc:
                self.decode_errors[type(exc).__name__] += 1
                self.last_decode_error = str(exc)
        self.timeouts += sum(len(v) for v in waiting.values())
        return replies

    def _stray(self, msg) -> None:
        self.stray += 1
        try:
            self.late.append(c.decode_reply(msg))
        except c.DecodeError as exc:
            self.decode_errors[type(exc).__name__] += 1
            self.last_decode_error = str(exc)
        del self.late[:-64]

    def take_late(self) -> list[c.Reply]:
        late, self.late = self.late, []
        return late

    @staticmethod
    def _key(req: c.Request) -> tuple[int, bytes]:
        reply_id, echo = c.reply_for(req)
        return reply_id, bytes(echo)

    def request(self, frame: c.Frame, timeout: float, retries: int = 1) -> c.Reply | None:
        for _ in range(max(1, retries)):
            reply = self.exchange([frame], timeout)[0]
            if reply is not None:
                return reply
        return None

    def drain(self) -> None:
        """Read whatever replies are queued (late ones), without waiting."""
        while (msg := self.receive(0.0)) is not None:
            self._stray(msg)

    # ------------------------------------------------------------ startup
    def startup(self, joints, settings, log=print) -> list[ModuleInfo]:
        """Find every configured module, reset it, home it if needed, check its limits."""
        t, r = settings.startup_timeout_s, settings.startup_retries
        infos = []
        for j in joints:
            mid = j.module_id
            version = self.request(c.get_param(mid, c.P_VERSION), t, r)
            if version is None:
                raise StartupError(
                    f"module {mid} ({j.name}) did not answer the firmware version query "
                    f"(0x{c.ID_GET + mid:03X}: 0A 1D) within {t} s x {r}: is the arm (or sim_arm) "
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
                time.sleep(0.01)
        for info, j in zip(infos, joints):
            info.limits = self._check_limits(info.module_id, j, settings, t, r)
        return infos

    def _state(self, mid: int, t: float, r: int) -> int:
        reply = self.request(c.get_param(mid, c.P_STATE), t, r)
        if reply is None:
            raise StartupError(f"module {mid} did not answer the state word query (0x27)")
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
