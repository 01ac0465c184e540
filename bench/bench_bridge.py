"""Sustained cycle rate of arm_bridge against emulated PowerCube modules.

Run inside the namespace:
    tools/isolate .venv/bin/python bench/bench_bridge.py [--seconds 5]

The module side (emulated modules on udp_multicast with the 1 Mbit/s bus
model, an ideal joint integrator at 1 kHz, and a controller publishing
commands at 100 Hz) runs in a child process, as sim_arm and the
controller would, serving the bus in one loop as sim_arm does; the bridge
runs here, with each cycle's start recorded. Both sides filter their own
echoes, as the rig's processes do.
Cases: powercube7 at its configured 100 Hz, powercube7 asked for 1 kHz (its
ceiling), vertical2 at 1 kHz in torque mode (its controller's mode). Reports
achieved rate, period error p50/p99, overruns, reply timeouts (also as a share
of the frames the bridge sent: a cycle does not wait for a late ack, so a rate
the bus cannot carry shows as timeouts, not as a lower rate) and late replies.

Both sides run at the priorities the launcher gives the rig
(config/realtime.yaml) once their start-up is done: the bridge at
arm_bridge's, the module side at sim_arm's with its CAN service at
sim_arm_can's, memory locked. Without the privilege both run SCHED_OTHER and
the header says so: such a figure is not what `make run` gets.
"""
from __future__ import annotations

import argparse
import json
import dataclasses
import os
import platform
import signal
import subprocess
import sys
import threading
import time

import numpy as np

URL = "udpm://239.255.76.67:7799?ttl=0&recv_buf_size=2097152"
PORT = 43500


def serve(rig_name: str, bitrate: int, fifo: bool) -> None:
    """Child: modules + joints + a 100 Hz controller in the rig's mode, until SIGTERM.
    The bus is served as sim_arm serves it: in the one loop, between any two pieces
    of work and whenever its socket is readable, with its own echoes filtered out."""
    import select

    import can
    import lcm
    import rig
    from powercube import echo_filter, ids
    from powercube.canbus import enlarge_receive_buffer
    from rigcommon import realtime
    from rigcommon.config import channel, load_rig
    from sim_arm.module_bus import ModuleBus
    from sim_arm.powercube_module import EmulatedModule

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    r = load_rig(rig_name)
    bus = can.Bus(interface="udp_multicast", channel="239.74.163.2", port=PORT, fd=False)
    enlarge_receive_buffer(bus)
    echo_filter.attach(bus, ids.reply_ids())
    modules = [EmulatedModule(j, watchdog_timeout=0.1) for j in r.joints]
    mbus = ModuleBus(bus, modules, bitrate=bitrate)
    lc = lcm.LCM(URL)
    session = [None]
    lc.subscribe(channel("status"), lambda _c, d: session.__setitem__(0, rig.joint_status_t.decode(d).session))
    q = [0.0] * len(modules)
    # the rig's own modes: velocity for the 7-DOF arm, torque (N·m) for the 2-DOF arm
    torque = rig_name == "vertical2"
    mode = rig.joint_command_t.TORQUE if torque else rig.joint_command_t.VELOCITY
    amplitude = 0.5 if torque else 0.2
    if fifo:        # as sim_arm once its start-up is done: this loop, the bus's service with it
        realtime.raise_thread(0, "sim_arm")
        realtime.lock_memory()
    waited_on = [lc.fileno(), mbus.fileno()]
    last = next_cmd = next_step = time.monotonic()
    seq = 0
    print("ready", flush=True)
    first_status = [None]
    while not stop.is_set():
        now = time.monotonic()
        if now >= next_step:             # the joints at 1 kHz, as sim_arm's physics
            next_step = max(next_step + 0.001, now - 0.001)
            dt, last = now - last, now
            with mbus.lock:
                for k, m in enumerate(modules):
                    v = m.drive.velocity if m.drive.kind == "velocity" else 0.0
                    q[k] += v * dt
                    m.update(now, q[k], v)
        if session[0] is not None and first_status[0] is None:
            first_status[0] = now
        # a controller that starts with the bridge waits out the bridge's start guard
        if session[0] is not None and now >= next_cmd and now - first_status[0] > 0.5:
            next_cmd = now + 0.01
            cmd = rig.joint_command_t()
            cmd.utime, cmd.seq, cmd.session, cmd.mode = int(time.time() * 1e6), seq, session[0], mode
            cmd.value = [amplitude * np.sin(0.5 * now + k) for k in range(len(modules))]
            cmd.n = len(cmd.value)
            seq += 1
            lc.publish(channel("command"), cmd.encode())
        mbus.serve()
        asked = max(0.0, min(next_step, mbus.next_send_time()) - time.monotonic())
        try:
            readable, _, _ = select.select(waited_on, [], [], asked)
        except InterruptedError:         # SIGTERM
            break
        mbus.serve(slept=asked)
        if waited_on[0] in readable:
            lc.handle_timeout(0)
    bus.shutdown()


def measure(rig_name: str, cycle_hz: float, seconds: float, bitrate: int, fifo: bool) -> dict:
    import cProfile
    import can
    import lcm
    import rig as rig_types
    from arm_bridge.bridge import Bridge
    from powercube import echo_filter, ids
    from powercube.canbus import enlarge_receive_buffer
    from arm_bridge.safety import Settings
    from rigcommon import realtime
    from rigcommon.config import load_rig, process_config

    child = subprocess.Popen([sys.executable, __file__, "--serve", rig_name, "--bitrate", str(bitrate),
                              *(["--fifo"] if fifo else [])], stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == "ready"
        r = load_rig(rig_name)
        settings = dataclasses.replace(Settings.from_config(process_config("bridge", rig_name)),
                                       cycle_hz=cycle_hz)
        bus = can.Bus(interface="udp_multicast", channel="239.74.163.2", port=PORT, fd=False)
        enlarge_receive_buffer(bus)
        echo_filter.attach(bus, ids.host_ids())        # as arm_bridge's open_bus
        bridge = Bridge(r, settings, lcm.LCM(URL), bus)
        if fifo:        # as arm_bridge's main: homing and the cycle at its priority, memory locked
            realtime.raise_thread(0, "arm_bridge")
            realtime.lock_memory()
        bridge.start()
        starts: list[float] = []
        inner = bridge.cycle

        def timed_cycle(**kw):
            starts.append(time.monotonic())
            inner(**kw)
        bridge.cycle = timed_cycle
        stop = threading.Event()
        threading.Timer(seconds, stop.set).start()
        if os.environ.get("BENCH_PROFILE"):
            prof = cProfile.Profile()
            prof.runcall(bridge.run, stop)
            prof.dump_stats(f"/tmp/bench_bridge_{rig_name}_{cycle_hz:g}.prof")
        else:
            bridge.run(stop)
        bus.shutdown()
    finally:
        if fifo:
            realtime.lower_self()       # the next case starts its processes SCHED_OTHER, as the launcher does
        child.send_signal(signal.SIGTERM)
        child.wait(timeout=10)
    t = np.asarray(starts[int(0.5 * cycle_hz):])          # skip the first half second
    period = np.diff(t)
    err = np.abs(period - 1.0 / cycle_hz) * 1e3
    d = bridge.driver
    return dict(rig=rig_name, n=len(r.joints), target_hz=cycle_hz,
                achieved_hz=(len(t) - 1) / (t[-1] - t[0]), p50_ms=float(np.percentile(err, 50)),
                p99_ms=float(np.percentile(err, 99)), overruns=bridge.overruns,
                timeouts=d.timeouts, late=d.stray, sent=d.sent, state=bridge.state, ok_state=rig_types.joint_status_t.OK,
                cycles=len(starts),
                frames=d.sent + d.received)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seconds", type=float, default=5.0)
    p.add_argument("--bitrate", type=int, default=1_000_000)
    p.add_argument("--serve", default=None, help=argparse.SUPPRESS)
    p.add_argument("--fifo", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.serve:
        serve(args.serve, args.bitrate, args.fifo)
        return 0
    from rigcommon import realtime
    from rigcommon.netns import require_isolated
    require_isolated("bench_bridge")
    fifo, why = realtime.available()
    print(f"# {platform.node()} {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load {os.getloadavg()[0]:.2f}, bus model {args.bitrate / 1e6:g} Mbit/s, {args.seconds:g} s per case, "
          + ("the launcher's real-time priorities" if fifo else f"SCHED_OTHER ({why}): not what make run gets"))
    print("| rig | modules | target Hz | achieved Hz | period error p50 ms | p99 ms | overruns | "
          "reply timeouts | late replies | frames | final state |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    result = {"fifo": float(fifo)}
    for rig_name, hz in (("powercube7", 100.0), ("powercube7", 1000.0), ("vertical2", 1000.0)):
        m = measure(rig_name, hz, args.seconds, args.bitrate, fifo)
        key = f"{rig_name}_{hz:g}hz"
        result.update({f"{key}_achieved_hz": m["achieved_hz"], f"{key}_p50_ms": m["p50_ms"],
                       f"{key}_p99_ms": m["p99_ms"], f"{key}_ok": float(m["state"] == m["ok_state"]),
                       # a cycle that does not wait: a rate above what the bus carries shows here
                       f"{key}_timeout_pct": 100.0 * m["timeouts"] / max(1, m["sent"])})
        print(f"| {m['rig']} | {m['n']} | {m['target_hz']:g} | {m['achieved_hz']:.1f} | {m['p50_ms']:.3f} | "
              f"{m['p99_ms']:.3f} | {m['overruns']} | {m['timeouts']} | {m['late']} | {m['frames']} | "
              f"{m['state']} |", flush=True)
    print("RESULT " + json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
