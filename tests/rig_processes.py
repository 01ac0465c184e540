"""Starting real rig processes for integration tests, the way the launcher
does (the process table, tools/rigtools/orchestration/process_table.py), and
a small LCM client."""
from __future__ import annotations

import signal
import subprocess
import time
from contextlib import contextmanager

import lcm
import numpy as np

import rig
from rigcommon.config import REPO_ROOT, lcm_url
from rigtools.orchestration.launcher import default_law, flush_pending_writes
from rigtools.orchestration.process_table import process_specs
from rigtools.orchestration.procs import ManagedProcess

READY_TIMEOUT_S = 60


def interrupt(proc, timeout: float = 60) -> None:
    """End a process the test started as Ctrl-C would, then by SIGKILL if it does not stop
    in `timeout` s: whatever the test found, nothing it started keeps running."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()


def spin(lc, seconds, until=None, step_ms=10) -> bool:
    """Handle `lc` for `seconds`, or until `until()` holds (then True)."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        lc.handle_timeout(step_ms)
        if until is not None and until():
            return True
    return until is None


class Bus:
    """The test's LCM client: keeps the latest message per channel and every
    message of the channels asked for."""

    def __init__(self, keep=()):
        self.lc = lcm.LCM(lcm_url())
        self.latest, self.kept = {}, {ch: [] for ch in keep}
        self.running = {}
        types = {"ARM_STATUS": rig.joint_status_t, "VISION_FEATURES": rig.vision_features_t,
                 "SIM_TRUTH": rig.sim_truth_t, "PROCESS_STATUS": rig.process_status_t,
                 "CONTROLLER_STATUS": rig.controller_status_t, "ARM_COMMAND": rig.joint_command_t}
        for ch, cls in types.items():
            sub = self.lc.subscribe(ch, lambda c, data, cls=cls: self._on(c, cls.decode(data)))
            sub.set_queue_capacity(10000)

    def _on(self, ch, msg):
        self.latest[ch] = msg
        if ch in self.kept:
            self.kept[ch].append(msg)
        if ch == "PROCESS_STATUS" and msg.state == rig.process_status_t.RUNNING:
            self.running[msg.name] = msg.pid

    def spin(self, seconds, until=None):
        return spin(self.lc, seconds, until, step_ms=10)

    def publish_target(self, xyz, task="test", phase="scored"):
        msg = rig.target_t()
        msg.utime, msg.seq, msg.task, msg.phase, msg.task_time = int(time.time() * 1e6), 0, task, phase, 0.0
        msg.kind, msg.n, msg.value, msg.velocity = rig.target_t.TASK_SPACE, 3, [float(v) for v in xyz], [0.0] * 3
        self.lc.publish("TARGET", msg.encode())

    def publish_velocity(self, q_dot, seq):
        status = self.latest["ARM_STATUS"]
        cmd = rig.joint_command_t()
        cmd.utime, cmd.seq, cmd.session, cmd.features_seq = int(time.time() * 1e6), seq, status.session, -1
        cmd.mode, cmd.n, cmd.value = rig.joint_command_t.VELOCITY, len(q_dot), [float(v) for v in q_dot]
        self.lc.publish("ARM_COMMAND", cmd.encode())


@contextmanager
def started(names, rig_name, tmp_path, bus: Bus, law=None, model=None, lcm_url=None):
    """Start the named processes in order, each waited for on PROCESS_STATUS
    (on `lcm_url` when given: `bus` must listen there too)."""
    class Args:
        pass
    args = Args()
    args.rig, args.law, args.lcm_url = rig_name, law or default_law(rig_name), lcm_url
    specs = process_specs(args, tmp_path, model)
    procs: list[ManagedProcess] = []
    # As the launcher does: the page cache of the previous tests' logs written back first. Left to the
    # kernel, a writeback lands inside the test and stalls loopback UDP between the bridge and the
    # emulated modules (up to 100 ms under a large one: bench/probe_loopback_latency.py).
    flush_pending_writes()
    try:
        for name in names:
            proc = specs[name]
            proc.start()
            procs.append(proc)
            ok = bus.spin(READY_TIMEOUT_S, until=lambda: bus.running.get(name) == proc.pid
                          or proc.exit_code() is not None)
            assert ok and proc.exit_code() is None, f"{name} did not start:\n{proc.tail(30)}"
        yield procs
    finally:
        for proc in reversed(procs):
            proc.stop()


def wait_accepting(bus: Bus, seconds=1.0):
    """Past the bridge's start guard: the first status plus its guard time."""
    assert bus.spin(30, until=lambda: "ARM_STATUS" in bus.latest)
    bus.spin(seconds)


def sinusoid_motion(bus: Bus, seconds, amplitude, joints, n, period=2.0):
    t0, seq = time.monotonic(), 0
    while (t := time.monotonic() - t0) < seconds:
        q_dot = np.zeros(n)
        q_dot[joints] = amplitude * np.sin(2 * np.pi * t / period)
        bus.publish_velocity(q_dot, seq)
        seq += 1
        bus.spin(0.02)
