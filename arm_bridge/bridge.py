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

import gc
import logging
import math
import secrets
import select
import threading
import time
from collections import deque

import rig
from powercube import codec as c
from rigcommon.config import channel
from rigcommon.heartbeat import Heartbeat
from rigcommon.lcm_decode import Undecodable, decode

from .driver import PowerCubeDriver
from .safety import REASONS, CommandGate, JointLimits, SafetyBoundary, Settings

log = logging.getLogger("arm_bridge")
S = rig.joint_status_t
MOTION_FOR = {"velocity": c.FVEL_EXT, "current": c.FCUR_EXT, "ramp": c.FRAMP_EXT}
PARAM_FOR = {"velocity": c.P_VELOCITY, "current": c.P_CURRENT}
QUEUE_CAPACITY = 2000          # LCM messages per subscription waiting to be read
DRAIN_FRACTION = 0.25          # at most this part of a cycle reading LCM at its start
LATE_REPLY_GRACE_S = 0.002     # replies still on their way get this long to arrive before being discarded
MIN_WINDOW_FRACTION = 0.5      # a velocity estimate needs acks spanning this part of velocity_window_s
MODULE_STATE_MASK = 0x7FFFFFFF  # joint_status_t.module_state is int32; no state bit is that high
MAX_TRAFFIC_FRAMES = 0x7FFF    # can_frame_t.n is int16: frames per CAN_TRAFFIC message
METRICS_PERIOD_S = 1.0         # cycle rate and age percentile over this window
# A module is silent after module_timeout_s *and* this many driving cycles in a row
# without a reply from it: one cycle in which the bridge itself was stopped (this
# VM class's host takes a vCPU away for ~100 ms when both are busy) is not the
# modules' silence. At the configured rates the timeout spans
# 10 (100 Hz) or 100 (1 kHz) cycles, so a module that really went quiet is not
# judged later than before.
SILENT_CYCLES = 3
US = 1e6                       # µs per s (LCM utime)


class Bridge:
    """`clock` (monotonic s) times the cycle, timeouts and silences; `wall_clock`
    (epoch s, the time base of LCM utimes and of python-can's frame time stamps)
    stamps messages and ages the values read from the bus."""

    def __init__(self, rig_cfg, settings: Settings, lc, bus, can_log=None,
                 session: int | None = None, clock=time.monotonic, name: str = "arm_bridge",
                 wall_clock=time.time):
        self.rig, self.s, self.lc, self.clock, self.wall_clock = rig_cfg, settings, lc, clock, wall_clock
        self.joints = list(rig_cfg.joints)
        self.n = len(self.joints)
        self.ids = [j.module_id for j in self.joints]
        self.session = session if session is not None else secrets.randbits(63)
        self.limits = [JointLimits.from_joint(j, settings) for j in self.joints]
        self.gate = CommandGate(self.n, self.session, settings, joints=self.joints)
        self.boundary = SafetyBoundary(self.limits, settings)
        self.can_log = can_log
        self._traffic: list[tuple[int, object]] = []
        self.driver = PowerCubeDriver(bus, clock=clock, on_frame=self._on_frame, wall_clock=wall_clock)
        self.hb = Heartbeat(lc, name)
        for reason in ("undecodable",) + REASONS:
            self.hb.counters[f"rejected_{reason}"] = 0
        self.hb.counters["request_undecodable"] = self.hb.counters["request_wrong_session"] = 0
        self.ch_status, self.ch_traffic = channel("status"), channel("can_traffic")
        self.ch_age = channel("status_age")
        self.hb.counters["stale_statuses"] = 0
        self.hb.metrics["position_age_p99_ms"] = 0.0
        self._ages: list[float] = []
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
        self.unanswered = [0] * self.n     # driving cycles in a row without a reply, per module
        # socket arrival time (epoch s) of the reply each published value came from
        self.t_q = [math.nan] * self.n
        self.t_qd = [math.nan] * self.n
        self.t_state = [math.nan] * self.n
        self._q_window = [deque() for _ in range(self.n)]   # (arrival, position) for the velocity estimate
        self.cycle_late = 0.0
        self._polls = [(k, PARAM_FOR[p]) for p in settings.poll for k in range(self.n)]
        self._poll_next = 0
        self._next_state_poll = 0.0
        self._state_next = 0
        self._halted_next = 0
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
        rejection = self.gate.check(cmd, self.clock(), int(self.wall_clock() * US))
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
        # Everything built so far lives to the end: out of the collector's way, so a
        # full collection (~0.1 s over this heap) never stalls a cycle.
        gc.collect()
        gc.freeze()
        infos = self.driver.startup(self.joints, self.s, log=log.info)
        for info in infos:
            log.info("module %d (%s): firmware 0x%04X serial %d limits %s", info.module_id,
                     info.name, info.version, info.serial, info.limits)
        self.words = [info.state for info in infos]
        self.t_state = [self.wall_clock()] * self.n
        self._read_positions()
        self._discard_late()
        # silence is counted from here: the start-up exchanges above wait up to
        # startup_timeout_s for each lost frame, which is not a module going quiet
        self.last_reply = [self.clock()] * self.n
        self.unanswered = [0] * self.n
        self.boundary.latch(self.q)
        self.state, self.message = S.OK, "holding: no command yet"
        self.hb.state = rig.process_status_t.RUNNING

    def _read_positions(self) -> None:
        missing = list(range(self.n))
        for _ in range(self.s.startup_retries):      # a lost frame is asked again, like every start-up request
            frames = [c.get_param(self.ids[k], c.P_POS_STATE_DIO) for k in missing]
            replies = self.driver.exchange(frames, self.s.startup_timeout_s)
            for k, reply, arrived in zip(list(missing), replies, self.driver.arrival):
                if reply is not None:
                    self.q[k] = reply.value.position
                    self.t_q[k] = self.t_qd[k] = arrived
                    missing.remove(k)
            if not missing:
                break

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
        """Cycles at cycle_hz until `stop`. Between cycles it sleeps: LCM is read at
        each cycle's start, where the news is first used (waking for every command
        as it came cost a wake-up, ~40 µs of CPU on these VMs, per command)."""
        period = self.s.period
        next_t = self.clock()
        while not stop.is_set():
            self.cycle_late = max(0.0, self.clock() - next_t)
            if self.cycle_late > period:
                # this process was off the CPU (the whole machine stalled, measured 50-110 ms):
                # the modules could not answer requests it did not send, so that is not their silence
                self.last_reply = [t + self.cycle_late for t in self.last_reply]
            self.cycle(deadline=next_t + self.s.ack_wait_fraction * period)
            next_t += period
            now = self.clock()
            if now > next_t + period:      # a whole cycle behind: start afresh, no burst of cycles
                self.overruns += 1
                next_t = now
            wait = next_t - self.clock()
            if wait > 0:
                time.sleep(wait)
        self.stop()

    def _drain_lcm(self) -> None:
        """Read what has arrived, for at most DRAIN_FRACTION of a cycle (the rest waits)."""
        fd = self.lc.fileno()
        end = self.clock() + DRAIN_FRACTION * self.s.period
        while select.select([fd], [], [], 0)[0]:
            self.lc.handle()
            if self.clock() >= end:
                break

    def cycle(self, deadline: float | None = None) -> None:
        """One control cycle: news first (LCM, then every CAN reply that arrived
        since the last exchange), then the modules' frames, the acks until
        `deadline` (monotonic s; default: ack_wait_fraction of a cycle from now),
        ARM_STATUS and its ages."""
        started = self.clock()
        self._drain_lcm()
        self.driver.drain()
        self._take_replies(self.driver.take_late())
        now = self.clock()
        if deadline is None:
            deadline = now + self.s.ack_wait_fraction * self.s.period
        if self.state not in (S.FAULT, S.HALTED):
            # a bad state word that arrived late stops motion now (silence is judged
            # after this cycle's exchange: a late cycle is not a silent module)
            self._check_faults(now, [], silence=False)
        if self._pending_halt:
            self._pending_halt = False
            self._halt_all(S.HALTED, "halted by ARM_BRIDGE_REQUEST; send RESET_FAULT to resume")
        if self._pending_reset:
            self._pending_reset = False
            self._reset_modules()
        frames: list[c.Frame] = []
        driving = self.state not in (S.FAULT, S.HALTED)
        if driving:
            wall = self.wall_clock()
            ages = [wall - min(tq, tv) for tq, tv in zip(self.t_q, self.t_qd)]
            plan = self.boundary.plan(now, self.command, self.command_time, self.q, self.qd, ages)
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
        # The motion frames go first and alone, so their acks (the positions) come
        # back after the fewest frames on the wire; then the watchdog refresh (every
        # cycle: the cycle is at most half the module watchdog) and the polls.
        polls = self._next_polls(now, not driving)
        after = [c.watchdog_refresh()] + [c.get_param(self.ids[k], pid) for k, pid in polls]
        replies = []
        for batch in (frames, after):
            answers = self.driver.exchange(batch, max(0.0, deadline - self.clock())) if batch else []
            replies += zip(answers, self.driver.arrival)
        not_ok = self._take_replies(replies)
        now = self.clock()
        if not_ok and driving:
            # read the full state words (one ack window), so the fault message names the bits
            words = self.driver.exchange([c.get_param(self.ids[k], c.P_STATE) for k in not_ok],
                                         self.s.period * self.s.ack_wait_fraction)
            self._take_replies(list(zip(words, self.driver.arrival)))
        if driving:
            self.unanswered = [0 if t >= started else u + 1 for t, u in zip(self.last_reply, self.unanswered)]
            self._check_faults(now, not_ok)
        self._publish_status()
        if now >= self._next_traffic:
            self._publish_traffic()
            self._next_traffic = now + self.s.traffic_period_s
        self._metrics(now)

    def _next_polls(self, now: float, all_states: bool) -> list[tuple[int, int]]:
        if all_states:
            # halted: state words and positions (no motion acks carry them), as many modules
            # a cycle as the driving cycle polls (one at least), so the bus load stays the same
            out = []
            for _ in range(min(self.n, max(1, self.s.polls_per_cycle // 2))):
                out += [(self._halted_next, c.P_STATE), (self._halted_next, c.P_POS_STATE_DIO)]
                self._halted_next = (self._halted_next + 1) % self.n
            return out
        polls = []
        if now >= self._next_state_poll:
            # one module's full state word at a time, spread over the period: a cycle's
            # frames (and so its acks' latency) stay the same from cycle to cycle
            polls.append((self._state_next, c.P_STATE))
            self._state_next = (self._state_next + 1) % self.n
            self._next_state_poll = max(self._next_state_poll + self.s.state_poll_period_s / self.n,
                                        now - self.s.period)
        for _ in range(min(self.s.polls_per_cycle, len(self._polls))):
            polls.append(self._polls[self._poll_next])
            self._poll_next = (self._poll_next + 1) % len(self._polls)
        return polls

    def _take_replies(self, replies) -> list[int]:
        """(reply or None, socket arrival time) in arrival order -> state; modules reporting NOT_OK."""
        index = {mid: k for k, mid in enumerate(self.ids)}
        not_ok = []
        now = self.clock()
        estimate_v = "velocity" not in self.s.poll
        for reply, arrived in replies:
            if reply is None:
                continue
            k = index.get(reply.module_id)
            if k is None:
                continue
            self.last_reply[k] = now
            position = None
            if isinstance(reply, c.MotionAck) and reply.position is not None:
                position = reply.position
                if reply.short_state & c.SS_NOT_OK and k not in not_ok:
                    not_ok.append(k)
            elif isinstance(reply, c.ParamValue):
                if reply.param == c.P_STATE:
                    self.words[k], self.t_state[k] = reply.value, arrived
                elif reply.param == c.P_VELOCITY:
                    self.qd[k], self.t_qd[k] = reply.value, arrived
                elif reply.param == c.P_CURRENT:
                    self.current[k] = reply.value
                elif reply.param == c.P_POS_STATE_DIO:
                    position = reply.value.position
            if position is not None:
                if estimate_v:
                    self._estimate_velocity(k, position, arrived)
                self.q[k], self.t_q[k] = position, arrived
        if "current" not in self.s.poll:
            self.current = [v if self.sent_kind == "current" else 0.0 for v in self.sent_values]
        return not_ok

    def _estimate_velocity(self, k: int, position: float, arrived: float) -> None:
        """q̇ as the position difference over the last velocity_window_s of acks, timed
        by their socket arrival (not the nominal period: acks jitter by a fraction of it)."""
        window = self._q_window[k]
        window.append((arrived, position))
        while len(window) > 2 and arrived - window[1][0] >= self.s.velocity_window_s:
            window.popleft()
        t0, q0 = window[0]
        if arrived - t0 >= MIN_WINDOW_FRACTION * self.s.velocity_window_s:
            self.qd[k] = (position - q0) / (arrived - t0)
            self.t_qd[k] = arrived - 0.5 * (arrived - t0)    # the estimate is of the window's middle

    def _check_faults(self, now: float, not_ok: list[int], silence: bool = True) -> None:
        problems = []
        for k, (mid, j) in enumerate(zip(self.ids, self.joints)):
            silent = now - self.last_reply[k]
            if silence and silent > self.s.module_timeout_s and self.unanswered[k] >= SILENT_CYCLES:
                problems.append(f"module {mid} ({j.name}) not answering for {1e3 * silent:.0f} ms")
            elif self.words[k] & c.ST_FAULT_MASK or not self.words[k] & c.ST_HOME_OK:
                problems.append(f"module {mid} ({j.name}) state {c.describe_state(self.words[k])}")
            elif k in not_ok:
                # the state word read after the NOT_OK ack may not have come back in its
                # window: then the word in hand is older than the NOT_OK, and says so
                age = self.wall_clock() - self.t_state[k]
                problems.append(f"module {mid} ({j.name}) reports NOT_OK; its state word did not answer "
                                f"in time (last read {1e3 * age:.0f} ms ago: {c.describe_state(self.words[k])})"
                                if age > self.s.period else
                                f"module {mid} ({j.name}) reports NOT_OK, state {c.describe_state(self.words[k])}")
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
        self.t_state = [self.wall_clock()] * self.n
        self._read_positions()
        self._discard_late()   # replies from before the reset describe the old state
        now = self.clock()
        self.last_reply = [now] * self.n
        self.unanswered = [0] * self.n
        self.boundary.latch(self.q)
        self.command, self.command_time = None, None
        self.state, self.message = S.OK, "reset: holding until the next command"
        self.hb.message = ""
        self.hb.count("resets")
        log.warning("modules reset on request; holding")

    def _discard_late(self) -> None:
        time.sleep(LATE_REPLY_GRACE_S)
        self.driver.drain()
        self.driver.take_late()

    # ------------------------------------------------------------ outputs
    def _value_ages(self, wall: float) -> tuple[list[float], list[float], list[float]]:
        return ([wall - t for t in self.t_q], [wall - t for t in self.t_qd], [wall - t for t in self.t_state])

    def _stale(self, q_age: list[float], qd_age: list[float]) -> str:
        """Why this status is STALE ("" when every value is fresh and the cycle on time)."""
        bound = self.s.max_value_age_s
        if self.cycle_late > bound:
            return f"STALE: cycle {1e3 * self.cycle_late:.1f} ms late (bound {1e3 * bound:.0f} ms)"
        # A velocity estimated from positions is as fresh as its newest position; its
        # lag of half a window is the filter's, and is what ARM_STATUS_AGE reports.
        checked = [("position", q_age)] + ([("velocity", qd_age)] if "velocity" in self.s.poll else [])
        for what, ages in checked:
            k = max(range(self.n), key=lambda i: ages[i] if math.isfinite(ages[i]) else math.inf)
            if not ages[k] <= bound:
                return (f"STALE: module {self.ids[k]} ({self.joints[k].name}) {what} "
                        f"{1e3 * ages[k]:.1f} ms old (bound {1e3 * bound:.0f} ms)")
        return ""

    def _publish_status(self) -> None:
        wall = self.wall_clock()
        q_age, qd_age, state_age = self._value_ages(wall)
        state, message = self.state, self.message
        if state in (S.OK, S.WATCHDOG):
            stale = self._stale(q_age, qd_age)
            if stale:
                state, message = S.STALE, stale
                self.hb.count("stale_statuses")
        m = S()
        m.utime = int(wall * US)
        m.seq = self.status_seq
        self.status_seq += 1
        m.session, m.bridge_state, m.message, m.n = self.session, state, message, self.n
        m.position, m.velocity, m.current = list(self.q), list(self.qd), list(self.current)
        m.torque = [i * lim.torque_constant for i, lim in zip(self.current, self.limits)]
        m.module_state = [w & MODULE_STATE_MASK for w in self.words]
        cmd = self.command
        m.command_mode = cmd.mode if cmd is not None else 0
        m.command_received = list(self.command_received)
        m.command_applied = [float(x) for x in self.applied]
        m.last_command_seq = cmd.seq if cmd is not None else -1
        m.last_command_utime = cmd.utime if cmd is not None else 0
        m.last_features_seq = cmd.features_seq if cmd is not None else -1
        self.lc.publish(self.ch_status, m.encode())
        a = rig.joint_status_age_t()
        a.utime, a.seq, a.n = m.utime, m.seq, self.n
        us = lambda ages: [int(US * x) if math.isfinite(x) else -1 for x in ages]
        a.position_age_us, a.velocity_age_us, a.state_age_us = us(q_age), us(qd_age), us(state_age)
        a.cycle_late_us, a.max_age_us = int(US * self.cycle_late), int(US * self.s.max_value_age_s)
        self.lc.publish(self.ch_age, a.encode())
        self._ages.append(max(q_age))
        self.hb.tx += 1
        self.gate.status_published(self.clock())

    def _publish_traffic(self) -> None:
        if not self._traffic:
            return
        frames, self._traffic = self._traffic[:MAX_TRAFFIC_FRAMES], self._traffic[MAX_TRAFFIC_FRAMES:]
        m = rig.can_frame_t()
        m.utime = int(self.wall_clock() * US)
        m.seq = self.traffic_seq
        self.traffic_seq += 1
        m.n = len(frames)
        m.frame_utime = [int(msg.timestamp * US) for _, msg in frames]
        m.direction = [d for d, _ in frames]
        m.arbitration_id = [msg.arbitration_id for _, msg in frames]
        m.dlc = [msg.dlc for _, msg in frames]
        m.data = [bytes(msg.data).ljust(c.MAX_DLC, b"\0")[:c.MAX_DLC] for _, msg in frames]
        self.lc.publish(self.ch_traffic, m.encode())

    def _metrics(self, now: float) -> None:
        self.cycles += 1
        self._rate_n += 1
        if now - self._rate_t >= METRICS_PERIOD_S:
            self.hb.metrics["cycle_hz"] = self._rate_n / (now - self._rate_t) if self._rate_t else 0.0
            self._rate_t, self._rate_n = now, 0
            ages = sorted(x for x in self._ages if math.isfinite(x))
            if ages:
                self.hb.metrics["position_age_p99_ms"] = 1e3 * ages[min(len(ages) - 1, int(0.99 * len(ages)))]
            self._ages = []
        d = self.driver
        self.hb.counters.update(can_sent=d.sent, can_received=d.received, can_timeouts=d.timeouts,
                                can_stray=d.stray, can_late=d.late_replies, can_unsolicited=d.unsolicited,
                                can_unknown_module=d.unknown_module, can_foreign_id=d.foreign,
                                cycles=self.cycles, overruns=self.overruns)
        for name, value in d.decode_errors.items():
            self.hb.counters[f"can_decode_{name}"] = value
        self.hb.poll(now)

