"""A bridge against emulated PowerCube modules on a real udp_multicast bus and
a real LCM udpm bus (inside tools/isolate). The joints are a small integrator
(velocity drive: position += v·dt; current drive: J·q̈ = k_t·I − b·q̇), standing
in for sim_arm's pybullet physics."""
from __future__ import annotations

import dataclasses
import itertools
import os
import sys
import threading
import time

import can
import lcm

import rig
from arm_bridge.bridge import Bridge
from arm_bridge.safety import Settings
from powercube import codec as c
from powercube import echo_filter, ids
from powercube.canbus import enlarge_receive_buffer
from rigcommon import realtime
from rigcommon.config import channel, load_rig, process_config
from sim_arm.module_bus import ModuleBus
from sim_arm.powercube_module import EmulatedModule

GROUP = "239.74.163.2"
# The bridge, the module bus and the joints share one interpreter here: with
# the default 5 ms GIL switch interval a ready thread can wait several ms.
sys.setswitchinterval(0.0002)
_ports = itertools.count(43300)


def udp_bus(port: int, own_ids):
    """A bus opened as arm_bridge and sim_arm open theirs (powercube.canbus.open_bus,
    `own_ids`): the echoes of its own side's frames dropped in the kernel. Without
    that filter each side here read all 5 frames of a vertical2 cycle (3 requests,
    2 acks), not only the other side's, in one interpreter (and, until drain() skipped
    frames that are not replies, the bridge's drain() stopped at its first own echo,
    so old acks stayed queued and each cycle's exchange took one cycle's worth of
    them as its acks: a backlog that never shrank, positions 100-200 ms old, STALE)."""
    bus = can.Bus(interface="udp_multicast", channel=GROUP, port=port, fd=False)
    enlarge_receive_buffer(bus)
    echo_filter.attach(bus, own_ids)
    return bus


class Joints(threading.Thread):
    INERTIA, DAMPING = 0.02, 0.05

    def __init__(self, mbus: ModuleBus, start):
        super().__init__(daemon=True)
        self.mbus, self.stop_event = mbus, threading.Event()
        self.q = dict(zip(mbus.modules, start))
        self.qd = {mid: 0.0 for mid in mbus.modules}
        self.lost = set()   # module ids whose joint stops being updated

    def run(self):
        last = time.monotonic()
        while not self.stop_event.wait(0.0005):
            now = time.monotonic()
            dt, last = min(now - last, 0.02), now
            with self.mbus.lock:
                for mid, m in self.mbus.modules.items():
                    d = m.drive
                    if d.kind == "velocity":
                        self.qd[mid] = d.velocity
                    elif d.kind == "current":
                        acc = (d.torque - self.DAMPING * self.qd[mid]) / self.INERTIA
                        self.qd[mid] += acc * dt
                    else:
                        self.qd[mid] = 0.0
                    self.q[mid] += self.qd[mid] * dt
                    m.update(now, self.q[mid], self.qd[mid])


class Harness:
    """Modules + joints + a Bridge running in a thread + a test-side LCM."""

    def __init__(self, rig_name="powercube7", modules=None, start=None, module_watchdog=0.5,
                 **overrides):
        self.rig = load_rig(rig_name)
        port = next(_ports)
        self.url = f"udpm://239.255.76.67:{7700 + port % 100}?ttl=0&recv_buf_size=2097152"
        self.server, self.bus = udp_bus(port, ids.reply_ids()), udp_bus(port, ids.host_ids())
        n = len(self.rig.joints)
        start = start if start is not None else [0.0] * n
        self.modules = modules or [EmulatedModule(j, watchdog_timeout=module_watchdog, position=q)
                                   for j, q in zip(self.rig.joints, start)]
        self.mbus = ModuleBus(self.server, self.modules)
        self.joints = Joints(self.mbus, start)
        base = Settings.from_config(process_config("bridge", rig_name))
        # Bridge, modules, joints and the test share one interpreter here, so
        # values are often several ms old (the GIL, not the bus): STALE from
        # the rig's 3 ms bound would hide what these tests look at. The bound
        # itself is tested with its own setting (test_stale_values_are_flagged).
        overrides.setdefault("max_value_age_s", 0.1)
        self.settings = dataclasses.replace(base, **overrides)
        self.lc_bridge = lcm.LCM(self.url)
        self.lc = lcm.LCM(self.url)
        self.statuses: list = []
        self.process: list = []
        self.lc.subscribe(channel("status"), lambda _c, d: self.statuses.append(rig.joint_status_t.decode(d)))
        self.lc.subscribe(channel("process_status"),
                          lambda _c, d: self.process.append(rig.process_status_t.decode(d)))
        self.ages: list = []
        self.lc.subscribe(channel("status_age"), lambda _c, d: self.ages.append(rig.joint_status_age_t.decode(d)))
        self.traffic: list = []
        self.lc.subscribe(channel("can_traffic"), lambda _c, d: self.traffic.append(rig.can_frame_t.decode(d)))
        self.bridge = Bridge(self.rig, self.settings, self.lc_bridge, self.bus)
        self.stop_event = threading.Event()
        self.thread = threading.Thread(target=self._run_bridge, daemon=True)
        self.seq = 0

    def _run_bridge(self):
        # As in the rig (config/realtime.yaml): the bridge's cycle runs SCHED_FIFO where allowed,
        # so that the test process's other threads cannot hold it up
        prio = realtime.priority_of("arm_bridge")
        try:
            os.sched_setscheduler(threading.get_native_id(), os.SCHED_FIFO, os.sched_param(prio))
        except OSError:
            pass
        self.bridge.run(self.stop_event)

    def __enter__(self):
        self.mbus.start()
        # The modules' thread at sim_arm's CAN-thread priority (sim_arm_can in
        # config/realtime.yaml, sim_arm's service where its bus has no descriptor).
        # ModuleBus's thread raises itself only in a FIFO process, which this is not:
        # left SCHED_OTHER, it lost the one GIL to the FIFO bridge it serves and read
        # the bridge's requests 100-700 ms late (the joints then followed old commands).
        realtime.raise_thread(self.mbus._thread.native_id, "sim_arm_can")
        self.joints.start()
        self.bridge.start()
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.stop_event.set()
        self.thread.join(timeout=5)
        self.joints.stop_event.set()
        self.joints.join()
        self.mbus.stop()
        self.server.shutdown()
        self.bus.shutdown()

    # ------------------------------------------------------------ helpers
    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.lc.handle_timeout(10)

    def wait_status(self, predicate, timeout=3.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.lc.handle_timeout(10)
            if self.statuses and predicate(self.statuses[-1]):
                return self.statuses[-1]
        last = self.statuses[-1] if self.statuses else None
        raise AssertionError(f"status condition not met; last: state {getattr(last, 'bridge_state', None)} "
                             f"message {getattr(last, 'message', None)!r}")

    @property
    def session(self) -> int:
        return self.wait_status(lambda s: True).session

    def command(self, values, mode=rig.joint_command_t.VELOCITY, session=None, utime=None, n=None):
        m = rig.joint_command_t()
        m.utime = int(time.time() * 1e6) if utime is None else utime
        m.seq = self.seq
        self.seq += 1
        m.session = self.session if session is None else session
        m.features_seq = m.seq
        m.mode = mode
        m.value = [float(v) for v in values]
        m.n = len(m.value) if n is None else n
        self.lc.publish(channel("command"), m.encode())
        return m

    def stream(self, values, seconds, period=0.01, **kw):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.command(values, **kw)
            self.spin(period)

    def past_guard(self):
        self.wait_status(lambda s: True)
        self.spin(self.settings.start_guard_s + 0.05)

    def request(self, kind, session=None):
        m = rig.bridge_request_t()
        m.utime = int(time.time() * 1e6)
        m.session = self.session if session is None else session
        m.request = kind
        m.reason = "test"
        self.lc.publish(channel("bridge_request"), m.encode())

    def counter(self, name):
        return self.bridge.hb.counters.get(name, 0)

    def module_state(self, k):
        with self.mbus.lock:
            return self.modules[k].state


def module_words_halted(h: Harness) -> bool:
    return all(h.module_state(k) & c.ST_HALTED for k in range(len(h.modules)))
