"""The CAN side of the simulator: emulated PowerCube modules on a python-can bus.

    bus = powercube.canbus.open_bus("sim_arm", interface, channel, own_ids=ids.reply_ids())
    modules = [EmulatedModule(j, watchdog_timeout=0.1) for j in rig.joints]
    mbus = ModuleBus(bus, modules, bitrate=1_000_000)   # bitrate=None: no bandwidth model
    mbus.start()                       # receive thread; or serve it from your own loop:
    ... physics loop:                  #   mbus.serve() between steps; select on mbus.fileno()
                                       #   until mbus.next_send_time(); mbus.serve(slept=asked)
        with mbus.lock:                # the thread calls module.handle() under this lock
            drives = [m.drive for m in modules]
        step physics
        with mbus.lock:
            for m, q, qd in ...: m.update(t, q, qd)
    mbus.stop(); bus.shutdown()

Frames on a reply id (powercube.ids) are ignored: udp_multicast delivers
every bus's own frames back to it, so the modules' replies come back here
(sim_arm opens its bus with their echoes dropped in the kernel, so only
another module's replies get this far). Every other frame is counted once: handled, malformed (by DecodeError
class), for a module id that is not here (`foreign_module`), or with an id
that is neither a host nor a reply id (`foreign_id`). With `bitrate`, every
frame occupies the modelled bus for `powercube.canbus.frame_bits(dlc) /
bitrate` s: a request is handled when its transmission would be complete
and its reply is sent when the modelled bus has carried it, so the cycle
rate a host achieves is one a real 500 kbit/s or 1 Mbit/s PowerCube bus
could carry.
"""
from __future__ import annotations

import heapq
import itertools
import random
import threading
import time
from collections import Counter

import can

from powercube import codec as c
from powercube import ids
from powercube.canbus import frame_bits
from rigcommon.realtime import raise_this_thread


POLL_S = 0.005      # the bus thread's longest wait for a frame
ABSENT_S = 0.02     # back from a wait later than asked by more than this: the emulator was absent


class ModuleBus:
    def __init__(self, bus: can.BusABC, modules: list, bitrate: int | None = None,
                 clock=time.monotonic, frame_loss: float = 0.0, seed: int = 0):
        ids = [m.module_id for m in modules]
        if len(set(ids)) != len(ids):
            raise ValueError(f"duplicate module ids {ids}")
        self.bus = bus
        self.modules = {m.module_id: m for m in modules}
        self.bitrate = bitrate
        self.clock = clock
        self.lock = threading.RLock()
        self.rx = 0                  # host frames handled
        self.tx = 0                  # replies sent
        self.ignored = 0             # reply ids (own echoes), error and remote frames
        self.foreign_module = 0      # host frames for module ids that are not on this bus
        self.foreign_id = 0          # ids that are neither host→module nor reply ids
        self.malformed: Counter[str] = Counter()   # by DecodeError class name
        self.send_errors = 0
        self.last_error = ""
        # Fault injection: this fraction of the host's frames never reaches the modules.
        self.frame_loss = frame_loss
        self.lost = 0
        self._loss_rng = random.Random(seed)
        self.bus_busy_until = 0.0    # bandwidth model
        self.bus_time = 0.0          # seconds of modelled bus occupancy
        self._due: list = []         # heap of (send time, n, can.Message)
        self._last_sent = -1.0       # when the last queued reply went out (bandwidth model)
        self._n = itertools.count()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.absences = 0            # times this thread was off the CPU longer than ABSENT_S
        self.absent_s = 0.0          # the longest of them, s
        self._served_at: float | None = None   # end of the last serve()

    # ------------------------------------------------------------ loop
    def poll(self, timeout: float = 0.0) -> int:
        """Handle frames arriving within `timeout` s and send due replies; returns frames handled."""
        end = self.clock() + timeout
        handled = 0
        while True:
            self._send_due()
            now = self.clock()
            wait = end - now
            if self._due:
                wait = min(wait, self._next_send() - now)
            asleep = self.clock()
            msg = self.bus.recv(timeout=max(0.0, wait))
            self.excuse_absence(self.clock() - asleep - max(0.0, wait))
            if msg is not None and self.frame_loss and self._loss_rng.random() < self.frame_loss:
                self.lost += 1
                continue
            if msg is not None:
                handled += self.dispatch(msg)
                continue
            empty_at = self.clock()          # the socket was empty until now: every frame sent before is handled
            with self.lock:
                for module in self.modules.values():
                    module.heard_until = empty_at
            if self.clock() >= end:
                self._send_due()
                return handled

    def serve(self, slept: float = 0.0) -> int:
        """poll(0) for a caller's own loop, which calls it between any two pieces of its
        work: back here later than the last serve() plus `slept` (the time the loop asked
        to wait since) by more than ABSENT_S, the whole machine stalled, wherever in the
        loop it was, and that time is excused before the bus is read."""
        if self._served_at is not None:
            self.excuse_absence(self.clock() - self._served_at - slept)
        handled = self.poll(0.0)
        self._served_at = self.clock()
        return handled

    def fileno(self) -> int | None:
        """The bus's file descriptor, for a caller's select(); None when the interface has none."""
        try:
            fd = self.bus.fileno()
        except NotImplementedError:
            return None
        return fd if isinstance(fd, int) and fd >= 0 else None

    def next_send_time(self) -> float:
        """When (clock s) the next queued reply is due; inf when none is queued."""
        return self._next_send() if self._due else float("inf")

    def excuse_absence(self, overslept: float) -> None:
        """The thread serving the bus back later than it asked by more than ABSENT_S:
        the machine stalled it (measured: 50-110 ms, the kernel's real-time budget or
        the hypervisor); a real module, which never stops, would not have been away.
        Excused before `heard_until` moves past the stall, so no watchdog judges it as
        silence."""
        if overslept <= ABSENT_S:
            return
        self.absences += 1
        self.absent_s = max(self.absent_s, overslept)
        with self.lock:
            for module in self.modules.values():
                module.excuse(overslept)

    def dispatch(self, msg: can.Message) -> int:
        """Handle one received frame (replies queued or sent); returns 1 if handled."""
        if msg.is_error_frame or msg.is_remote_frame:
            self.ignored += 1
            return 0
        kind = ids.kind_of(msg.arbitration_id)
        if kind is ids.IdKind.REPLY:
            self.ignored += 1
            return 0
        if kind is ids.IdKind.FOREIGN:
            self.foreign_id += 1
            return 0
        now = self.clock()
        ready = self._occupy(now, msg.dlc)
        if kind is ids.IdKind.BROADCAST:
            try:
                c.decode_request(msg)
            except c.DecodeError as exc:
                return self._malformed(exc)
            targets = list(self.modules.values())
        else:
            mid = ids.module_of(msg.arbitration_id)
            if mid not in self.modules:
                self.foreign_module += 1
                return 0
            targets = [self.modules[mid]]
        replies = []
        with self.lock:
            for module in targets:
                try:
                    replies += module.handle(msg, ready)
                except c.DecodeError as exc:
                    return self._malformed(exc)
        self.rx += 1
        for reply in replies:
            when = self._occupy(ready, reply.dlc)
            if self.bitrate:
                heapq.heappush(self._due, (when, next(self._n), reply))
            else:
                self._send(reply)
        self._send_due()
        return 1

    def _occupy(self, now: float, dlc: int) -> float:
        """Bandwidth model: when a frame starting no earlier than `now` has been carried."""
        if not self.bitrate:
            return now
        duration = frame_bits(dlc) / self.bitrate
        self.bus_busy_until = max(self.bus_busy_until, now) + duration
        self.bus_time += duration
        return self.bus_busy_until

    def _next_send(self) -> float:
        """When the next queued reply may go: when it is due, and never closer to
        the previous one than its own wire time (a late wake-up must not send a
        burst that no real bus could carry)."""
        msg = self._due[0][2]
        return max(self._due[0][0], self._last_sent + frame_bits(msg.dlc) / self.bitrate)

    def _send_due(self) -> None:
        while self._due and self._next_send() <= self.clock():
            self._send(heapq.heappop(self._due)[2])
            self._last_sent = self.clock()

    def _send(self, msg: can.Message) -> None:
        try:
            self.bus.send(msg)
            self.tx += 1
        except can.CanError as exc:
            self.send_errors += 1
            self.last_error = f"send failed: {exc}"

    def _malformed(self, exc: c.DecodeError) -> int:
        self.malformed[type(exc).__name__] += 1
        self.last_error = str(exc)
        return 0

    # ------------------------------------------------------------ thread
    def start(self) -> None:
        """Serve the bus from a daemon thread until stop()."""
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="module-bus", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        raise_this_thread("sim_arm_can")   # the modules' CAN service, above the bridge (no-op unless FIFO)
        while not self._stop.is_set():
            try:
                self.poll(POLL_S)             # the modules' watchdogs judge silence at this resolution
            except can.CanError as exc:  # one bad datagram must not kill the modules
                self.malformed["CanError"] += 1
                self.last_error = str(exc)

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None

    def counters(self) -> dict[str, int]:
        """For PROCESS_STATUS."""
        out = {"can_rx": self.rx, "can_tx": self.tx, "can_ignored": self.ignored,
               "can_foreign_module": self.foreign_module, "can_foreign_id": self.foreign_id,
               "can_send_errors": self.send_errors, "can_lost_injected": self.lost,
               "can_service_absences": self.absences}
        out.update({f"can_malformed_{k}": v for k, v in self.malformed.items()})
        return out
