"""The bridge process core: one poll loop over the LCM fd and the cycle timer
(as Drake's iiwa driver), the PowerCube driver on CAN, the safety boundary
in between, ARM_STATUS / CAN_TRAFFIC / PROCESS_STATUS out.

Commands: only the latest valid one is kept (each is checked on arrival,
every rejection counted, undecodable ones too). The LCM queues are deep
(a capacity-1 queue keeps the *oldest* message, drake#15234, and liblcm's
default of 30 drops the rest of a burst unseen), so every message that
reaches the bridge is counted; reading them is bounded per cycle, so a
flood of messages cannot stall the control cycle.
"""
from __future__ import annotations

import logging
import secrets
import select
import threading
import time

import rig
from rigcommon.config import channel
from rigcommon.heartbeat import Heartbeat
from rigcommon.lcm_decode import Undecodable, decode

from . import codec as c
from .driver import PowerCubeDriver
from .safety import REASONS, CommandGate, JointLimits, SafetyBoundary, Settings

log = logging.getLogger("arm_bridge")
S = rig.joint_status_t
MOTION_FOR = {"velocity": c.FVEL_EXT, "current": c.FCUR_EXT, "ramp": c.FRAMP_EXT}
PARAM_FOR = {"velocity": c.P_VELOCITY, "current": c.P_CURRENT}
QUEUE_CAPACITY = 2000          # LCM messages per subscription waiting to be read
DRAIN_FRACTION = 0.25          # at most this part of a cycle reading LCM at its start


class Bridge:
    def __init__(self, rig_cfg, settings: Settings, lc, bus, can_log=None,
                 session: int | None = None, clock=time.monotonic, name: str = "arm_bridge"):
        self.rig, self.s, self.lc, self.clock = rig_cfg, settings, lc, clock
        self.joints = list(rig_cfg.joints)
        self.n = len(self.joints)
        self.ids = [j.module_id for j in self.joints]
        self.session = session if session is not None else secrets.randbits(63)
        self.limits = [JointLimits.from_joint(j, settings) for j in self.joints]
        self.gate = CommandGate(self.n, self.session, settings, joints=self.joints)
        self.boundary = SafetyBoundary(self.limits, settings)
        self.can_log = can_log
        self._traffic: list[tuple[int, object]] = []
        self.driver = PowerCubeDriver(bus, clock=clock, on_frame=self._on_frame)
        self.hb = Heartbeat(lc, name)
        for reason in ("undecodable",) + REASONS:
            self.hb.counters[f"rejected_{reason}"] = 0
        self.hb.counters["request_undecodable"] = self.hb.counters["request_wrong_session"] = 0
        self.ch_status, self.ch_traffic = channel("status"), channel("can_traffic")
        for name, handler in (("command", self._on_command), ("bridge_request", self._on_request)):
            lc.subscribe(channel(name), handler).set_queue_capacity(QUEUE_CAPACITY)
        # state
        self.state = S.STARTING
        self.message = "starting"
        self.command = None
        self.command_time: float | None = None
        self.command_received = [0.0] * self.n
        self.applied = [0.0] * self.n
        self.sent_kind, self.sent_values = "none", [0.0] * self.n
        self.q = [0.0] * self.n
        self.qd = [0.0] * self.n
        self.current = [0.0] * self.n
        self.words = [0] * self.n
        self.last_reply = [0.0] * self.n
        self._prev_q: list[float] | None = None
        self._polls = [(k, PARAM_FOR[p]) for p in settings.poll for k in range(self.n)]
        self._poll_next = 0
        self._next_state_poll = 0.0
        self._next_refresh = 0.0
        self._next_traffic = 0.0
        self._pending_reset = self._pending_halt = False
        self.status_seq = self.traffic_seq = 0
        self.cycles = self.overruns = 0
        self._rate_t, self._rate_n = 0.0, 0

    # ------------------------------------------------------------ LCM inputs
    def _on_command(self, _channel, data) -> None:
        self.hb.rx += 1
        try:
            cmd = decode(rig.joint_command_t, data)
        except Undecodable as exc:
            self._reject("undecodable", f"{exc}", first=self.hb.counters["rejected_undecodable"] == 0)
            return
        rejection = self.gate.check(cmd, self.clock(), int(time.time() * 1e6))
        if rejection is not None:
            self._reject(rejection.reason, rejection.detail, rejection.first)
            return
        self.command, self.command_time = cmd, self.clock()
        self.command_received = list(cmd.value)

    def _reject(self, reason: str, detail: str, first: bool) -> None:
        self.hb.errors += 1
        self.hb.count(f"rejected_{reason}")
        if first:
            log.warning("rejected ARM_COMMAND (%s): %s", reason, detail)

    def _on_request(self, _channel, data) -> None:
        try:
            req = decode(rig.bridge_request_t, data)
        except Undecodable:
            self.hb.count("request_undecodable")
            return
        if req.session != self.session:
            self.hb.count("request_wrong_session")
            log.warning("ignored ARM_BRIDGE_REQUEST with session %d (ours %d)", req.session, self.session)
            return
        log.warning("ARM_BRIDGE_REQUEST %d: %s", req.request, req.reason)
        if req.request == rig.bridge_request_t.RESET_FAULT:
            self._pending_reset = True
        elif req.request == rig.bridge_request_t.HALT:
            self._pending_halt = True

    def _on_frame(self, direction: int, msg) -> None:
        self._traffic.append((direction, msg))
        if self.can_log is not None:
            self.can_log.on_message_received(msg)

    # ------------------------------------------------------------ start / stop
    def start(self) -> None:
        """Find, reset, home and check every module (raises driver.StartupError)."""
        infos = self.driver.startup(self.joints, self.s, log=log.info)
        for info in infos:
            log.info("module %d (%s): firmware 0x%04X serial %d limits %s", info.module_id,
                     info.name, info.version, info.serial, info.limits)
        now = self.clock()
        self.last_reply = [now] * self.n
        self.words = [info.state for info in infos]
        self._read_positions()
        self._discard_late()
        self.boundary.latch(self.q)
        self.state, self.message = S.OK, "holding: no command yet"
        self.hb.state = rig.process_status_t.RUNNING

    def _read_positions(self) -> None:
        frames = [c.get_param(mid, c.P_POS_STATE_DIO) for mid in self.ids]
        for k, reply in enumerate(self.driver.exchange(frames, self.s.startup_timeout_s)):
            if reply is not None:
                self.q[k] = reply.value.position

    def stop(self) -> None:
        """Halt every module (each acknowledged if it can), then flush the mirror."""
        self.driver.exchange([c.halt(mid) for mid in self.ids], self.s.startup_timeout_s)
        log.info("stopped: HALT sent to every module")
        self.hb.state = rig.process_status_t.STOPPING
        self.hb.message = "stopped: modules halted"
        self._publish_traffic()
        self.hb.publish()

    # ------------------------------------------------------------ loop
    def run(self, stop: threading.Event) -> None:
        fd = self.lc.fileno()
        period = self.s.period
        next_t = self.clock()
        while not stop.is_set():
            self.cycle()
            next_t += period
            now = self.clock()
            if now > next_t + period:
                self.overruns += 1
                next_t = now
            while not stop.is_set():
                wait = next_t - self.clock()
                if wait <= 0:
                    break
                if select.select([fd], [], [], wait)[0]:
                    self.lc.handle()
        self.stop()

    def _drain_lcm(self) -> None:
        """Read what has arrived, for at most DRAIN_FRACTION of a cycle (the rest waits)."""
        fd = self.lc.fileno()
        end = self.clock() + DRAIN_FRACTION * self.s.period
        while select.select([fd], [], [], 0)[0]:
            self.lc.handle()
            if self.clock() >= end:
                break

    def cycle(self) -> None:
        self._drain_lcm()
        now = self.clock()
        if self._pending_halt:
            self._pending_halt = False
            self._halt_all(S.HALTED, "halted by ARM_BRIDGE_REQUEST; send RESET_FAULT to resume")
        if self._pending_reset:
            self._pending_reset = False
            self._reset_modules()
        frames: list[c.Frame] = []
        driving = self.state not in (S.FAULT, S.HALTED)
        if driving:
            plan = self.boundary.plan(now, self.command, self.command_time, self.q, self.qd)
            motion = MOTION_FOR[plan.kind]
            frames += [c.set_motion(mid, motion, v) for mid, v in zip(self.ids, plan.values)]
            self.applied = plan.applied
            self.sent_kind, self.sent_values = plan.kind, plan.values
            self.state = S.WATCHDOG if plan.watchdog else S.OK
            self.message = plan.message
            if any(plan.clamped):
                self.hb.count("clamped_cycles")
        else:
            self.applied = [0.0] * self.n
            self.sent_kind, self.sent_values = "none", [0.0] * self.n
        if now >= self._next_refresh:
            frames.append(c.watchdog_refresh())
            # On a schedule, not `now + period`: cycle jitter would otherwise skip every other cycle.
            self._next_refresh = max(self._next_refresh + self.s.watchdog_refresh_s,
                                     now + 0.5 * self.s.watchdog_refresh_s)
        polls = self._next_polls(now, not driving)
        frames += [c.get_param(self.ids[k], pid) for k, pid in polls]
        replies = self.driver.exchange(frames, self.s.period * self.s.ack_wait_fraction)
        now = self.clock()
        # replies that missed the previous cycle's window still carry news (in order)
        not_ok = self._take_replies(self.driver.take_late() + replies, now)
        if not_ok and driving:
            # read the full state words now, so the fault message names the bits
            words = self.driver.exchange([c.get_param(self.ids[k], c.P_STATE) for k in not_ok],
                                         self.s.period * self.s.ack_wait_fraction)
            for k, r in zip(not_ok, words):
                if r is not None:
                    self.words[k] = r.value
        if driving:
            self._check_faults(now, not_ok)
        self._publish_status()
        if now >= self._next_traffic:
            self._publish_traffic()
            self._next_traffic = now + self.s.traffic_period_s
        self._metrics(now)

    def _next_polls(self, now: float, all_states: bool) -> list[tuple[int, int]]:
        polls = []
        if now >= self._next_state_poll or all_states:
            polls += [(k, c.P_STATE) for k in range(self.n)]
            self._next_state_poll = now + self.s.state_poll_period_s
        for _ in range(min(self.s.polls_per_cycle, len(self._polls))):
            polls.append(self._polls[self._poll_next])
            self._poll_next = (self._poll_next + 1) % len(self._polls)
        return polls

    def _take_replies(self, replies, now: float) -> list[int]:
        index = {mid: k for k, mid in enumerate(self.ids)}
        new_q = list(self.q)
        got_q = [False] * self.n
        polled_v = [False] * self.n
        not_ok = []
        for reply in replies:
            if reply is None:
                continue
            k = index.get(reply.module_id)
            if k is None:
                continue
            self.last_reply[k] = now
            if isinstance(reply, c.MotionAck) and reply.position is not None:
                new_q[k], got_q[k] = reply.position, True
                if reply.short_state & c.SS_NOT_OK and k not in not_ok:
                    not_ok.append(k)
            elif isinstance(reply, c.ParamValue):
                if reply.param == c.P_STATE:
                    self.words[k] = reply.value
                elif reply.param == c.P_VELOCITY:
                    self.qd[k], polled_v[k] = reply.value, True
                elif reply.param == c.P_CURRENT:
                    self.current[k] = reply.value
        dt = self.s.period
        for k in range(self.n):
            if got_q[k] and "velocity" not in self.s.poll and self._prev_q is not None:
                a = self.s.velocity_filter
                self.qd[k] += a * ((new_q[k] - self._prev_q[k]) / dt - self.qd[k])
            if "current" not in self.s.poll:
                self.current[k] = self.sent_values[k] if self.sent_kind == "current" else 0.0
        self._prev_q = list(new_q)
        self.q = new_q
        return not_ok

    def _check_faults(self, now: float, not_ok: list[int]) -> None:
        if not_ok:                # the polled words may be old: read the state of the modules at fault now
            replies = self.driver.exchange([c.get_param(self.ids[k], c.P_STATE) for k in not_ok],
                                           self.s.startup_timeout_s)
            for k, reply in zip(not_ok, replies):
                if isinstance(reply, c.ParamValue):
                    self.words[k] = reply.value
        problems = []
        for k, (mid, j) in enumerate(zip(self.ids, self.joints)):
            silent = now - self.last_reply[k]
            if silent > self.s.module_timeout_s:
                problems.append(f"module {mid} ({j.name}) not answering for {1e3 * silent:.0f} ms")
            elif self.words[k] & c.ST_FAULT_MASK or not self.words[k] & c.ST_HOME_OK:
                problems.append(f"module {mid} ({j.name}) state {c.describe_state(self.words[k])}")
            elif k in not_ok:
                problems.append(f"module {mid} ({j.name}) reports NOT_OK, state "
                                f"{c.describe_state(self.words[k])}")
        if problems:
            self._halt_all(S.FAULT, "FAULT: " + "; ".join(problems)
                           + ". All modules halted; send ARM_BRIDGE_REQUEST RESET_FAULT "
                             "(arm_bridge --request reset) to recover")

    def _halt_all(self, state: int, message: str) -> None:
        self.driver.send(c.halt_all())
        self.state, self.message = state, message
        self.hb.message = message
        self.hb.count("faults" if state == S.FAULT else "halts")
        self.command = None
        log.error("%s", message)
        self.hb.publish()          # at once: the launcher ends a run on a FAULT

    def _reset_modules(self) -> None:
        t = self.s.startup_timeout_s
        self._discard_late()
        replies = self.driver.exchange([c.reset(mid) for mid in self.ids], t)
        missing = [mid for mid, r in zip(self.ids, replies) if r is None]
        if missing:
            self.message = f"FAULT: reset not acknowledged by modules {missing}"
            log.error("%s", self.message)
            return
        for k, mid in enumerate(self.ids):
            if not self.words[k] & c.ST_HOME_OK:
                self.driver.exchange([c.home(mid)], t)
        words = self.driver.exchange([c.get_param(mid, c.P_STATE) for mid in self.ids], t)
        self.words = [r.value if r is not None else 0 for r in words]
        self._read_positions()
        self._discard_late()   # replies from before the reset describe the old state
        now = self.clock()
        self.last_reply = [now] * self.n
        self.boundary.latch(self.q)
        self.command, self.command_time = None, None
        self.state, self.message = S.OK, "reset: holding until the next command"
        self.hb.message = ""
        self.hb.count("resets")
        log.warning("modules reset on request; holding")

    def _discard_late(self) -> None:
        time.sleep(0.002)
        self.driver.drain()
        self.driver.take_late()

    # ------------------------------------------------------------ outputs
    def _publish_status(self) -> None:
        m = S()
        m.utime = int(time.time() * 1e6)
        m.seq = self.status_seq
        self.status_seq += 1
        m.session, m.bridge_state, m.message, m.n = self.session, self.state, self.message, self.n
        m.position, m.velocity, m.current = list(self.q), list(self.qd), list(self.current)
        m.torque = [i * lim.torque_constant for i, lim in zip(self.current, self.limits)]
        m.module_state = [w & 0x7FFFFFFF for w in self.words]
        cmd = self.command
        m.command_mode = cmd.mode if cmd is not None else 0
        m.command_received = list(self.command_received)
        m.command_applied = [float(x) for x in self.applied]
        m.last_command_seq = cmd.seq if cmd is not None else -1
        m.last_command_utime = cmd.utime if cmd is not None else 0
        m.last_features_seq = cmd.features_seq if cmd is not None else -1
        self.lc.publish(self.ch_status, m.encode())
        self.hb.tx += 1
        self.gate.status_published(self.clock())

    def _publish_traffic(self) -> None:
        if not self._traffic:
            return
        frames, self._traffic = self._traffic[:0x7FFF], self._traffic[0x7FFF:]
        m = rig.can_frame_t()
        m.utime = int(time.time() * 1e6)
        m.seq = self.traffic_seq
        self.traffic_seq += 1
        m.n = len(frames)
        m.frame_utime = [int(msg.timestamp * 1e6) for _, msg in frames]
        m.direction = [d for d, _ in frames]
        m.arbitration_id = [msg.arbitration_id for _, msg in frames]
        m.dlc = [msg.dlc for _, msg in frames]
        m.data = [bytes(msg.data).ljust(8, b"\0")[:8] for _, msg in frames]
        self.lc.publish(self.ch_traffic, m.encode())

    def _metrics(self, now: float) -> None:
        self.cycles += 1
        self._rate_n += 1
        if now - self._rate_t >= 1.0:
            self.hb.metrics["cycle_hz"] = self._rate_n / (now - self._rate_t) if self._rate_t else 0.0
            self._rate_t, self._rate_n = now, 0
        d = self.driver
        self.hb.counters.update(can_sent=d.sent, can_received=d.received, can_timeouts=d.timeouts,
                                can_stray=d.stray, can_late=d.late_replies, can_unsolicited=d.unsolicited,
                                can_unknown_module=d.unknown_module, can_foreign_id=d.foreign,
                                cycles=self.cycles, overruns=self.overruns)
        for name, value in d.decode_errors.items():
            self.hb.counters[f"can_decode_{name}"] = value
        self.hb.poll(now)

