"""sim_arm: the simulated arm below the CAN bus and the simulated cameras.

    sim_arm --rig powercube7|vertical2 [--can-interface I] [--can-channel C]
            [--lcm-url URL] [--gui] [--duration S] [--hide-led START:END ...]

One loop: physics steps paced against the wall clock (in batches behind a
render when needed), camera frames and SIM_TRUTH at the camera rates,
TARGET messages, PROCESS_STATUS at 1 Hz, and the emulated modules on the
CAN bus (sim_arm.module_bus.ModuleBus): the same thread waits on the bus, the
LCM socket and the next step, and serves the bus between the steps of a
batch. A second thread for the bus cost the GIL hand-overs and wake-ups of two
threads (a wake-up costs ~40 µs of CPU on these VMs); only an interface
without a file descriptor gets one.
"""
from __future__ import annotations

import argparse
import gc
import os
import select
import signal
import sys
import time

from rigcommon import config
from rigcommon.config import ConfigError

PROGRAM = "sim_arm"


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog=PROGRAM, description=(
        "pybullet simulation of the PowerCube 7-DOF arm or the 2-DOF vertical rig: "
        "emulated PowerCube modules on a python-can bus, rendered cameras and ground "
        "truth on LCM. Settings: config/rigs/<rig>.yaml, config/sim.yaml, "
        "config/transport.yaml."))
    p.add_argument("--rig", required=True, help="powercube7, vertical2, or a rig YAML path")
    p.add_argument("--can-interface", help="python-can interface (default from config/transport.yaml: udp_multicast)")
    p.add_argument("--can-channel", help="python-can channel (default 239.74.163.2 for udp_multicast)")
    p.add_argument("--can-bitrate", type=int, help="bitrate for real adapters and the bus-bandwidth model")
    p.add_argument("--lcm-url", help="LCM URL (default: LCM_DEFAULT_URL, else config/transport.yaml)")
    p.add_argument("--gui", action="store_true", help="open pybullet's window (needs a display)")
    p.add_argument("--can-loss", type=float, default=0.0, metavar="FRACTION",
                   help="fault injection: the emulated modules never receive this fraction of the host's frames")
    p.add_argument("--duration", type=float, help="stop after this many wall-clock seconds")
    p.add_argument("--hide-led", action="append", default=[], metavar="START:END",
                   help="fault injection: the end-effector LED is dark in this simulation-time "
                        "window (s; END may be empty for 'until the end'); repeatable. "
                        "At run time SIGUSR1 toggles the LED dark/lit")
    return p.parse_args(argv)


def fail(message: str, code: int = 2) -> None:
    print(f"{PROGRAM}: {message}", file=sys.stderr)
    raise SystemExit(code)


class Stop:
    def __init__(self):
        self.requested = False
        self.signal = None

    def __call__(self, signum, _frame):
        self.requested, self.signal = True, signum


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        rig = config.load_rig(args.rig)
        from .simulator import SimSettings, parse_windows
        settings = SimSettings.from_config(config.process_config("sim", rig.name),
                                           str(config.config_dir() / "sim.yaml"))
        hide = parse_windows(args.hide_led)
        url = config.lcm_url(args.lcm_url)
    except (ConfigError, ValueError) as exc:
        fail(str(exc))
    if args.gui and not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        fail("--gui needs a display (DISPLAY is not set)")
    if args.duration is not None and args.duration <= 0:
        fail("--duration must be > 0")

    import lcm
    import rig as rigtypes
    from powercube import ids
    from powercube.canbus import bus_settings, open_bus
    from rigcommon.heartbeat import Heartbeat
    from rigcommon.lcm_decode import Undecodable, decode
    from rigcommon.netns import require_isolated
    from rigcommon import realtime

    from .module_bus import ModuleBus
    from .simulator import Simulator

    if url.startswith("udpm"):
        require_isolated(PROGRAM)
    try:
        lc = lcm.LCM(url)
    except Exception as exc:  # lcm raises a bare RuntimeError/IOError
        fail(f"cannot open LCM at {url}: {exc}", 4)
    can_cfg = bus_settings(args.can_interface, args.can_channel, args.can_bitrate)
    try:
        bus = open_bus(PROGRAM, args.can_interface, args.can_channel, args.can_bitrate, own_ids=ids.reply_ids())
    except SystemExit:
        raise
    except Exception as exc:
        fail(f"cannot open CAN bus {can_cfg['interface']}:{can_cfg['channel']}: {exc}", 4)

    stop = Stop()
    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)

    sim = Simulator(rig, settings, gui=args.gui, hide_led_windows=hide)
    # Fault injection at run time: `kill -USR1 <pid>` darkens / relights the end-effector LED.
    signal.signal(signal.SIGUSR1, lambda *_: setattr(sim, "led_dark", not sim.led_dark))
    bitrate = can_cfg.get("bitrate") if settings.bus_bandwidth_model else None
    mbus = ModuleBus(bus, sim.modules, bitrate=bitrate, frame_loss=args.can_loss, seed=settings.seed)
    sim.lock = mbus.lock
    hb = Heartbeat(lc, PROGRAM)
    truth_channel = config.channel("truth")

    def on_target(_channel, data):
        try:
            msg = decode(rigtypes.target_t, data)
        except Undecodable:
            hb.errors += 1
            hb.count("target_undecodable")
            return
        hb.rx += 1
        if not sim.on_target(msg):
            hb.count("target_rejected")

    hb.counters["target_undecodable"] = hb.counters["target_rejected"] = 0
    # Deep queue: a burst of TARGETs is read and counted, not dropped unseen by liblcm (30).
    lc.subscribe(config.channel("target"), on_target).set_queue_capacity(2000)
    truth_camera = 0   # SIM_TRUTH goes out with this camera's frames (the fastest)
    for i, cam in enumerate(rig.cameras):
        if cam.rate_hz > rig.cameras[truth_camera].rate_hz:
            truth_camera = i

    def epoch_utime(sim_time: float) -> int:
        """Wall-clock time (µs since the epoch) of a simulation instant."""
        return int((time.time() - (time.monotonic() - sim.pacer.wall_of(sim_time))) * 1e6)

    worker = None
    if settings.render_process:
        from .render_worker import RenderWorker
        try:
            worker = RenderWorker(rig.path, settings, url, len(rig.cameras))
        except RuntimeError as exc:
            bus.shutdown()
            sim.close()
            fail(str(exc), 5)

    def render_stats():
        source = worker if worker is not None else sim.cameras
        return list(source.frames), list(source.render_seconds)

    last_frames, last_seconds = render_stats()
    last_steps = 0

    def publish_status(wall: float) -> None:
        nonlocal last_frames, last_seconds, last_steps
        rtf = sim.pacer.real_time_factor(wall)
        steps, last_steps = sim.pacer.steps - last_steps, sim.pacer.steps
        hb.metrics["real_time_factor"] = rtf if rtf is not None else 0.0
        hb.metrics["sim_time_s"] = sim.sim_time
        hb.metrics["lag_ms"] = 1e3 * max(0.0, sim.pacer.lag(wall))
        hb.metrics["step_us"] = 1e6 * sim.step_seconds / steps if steps else 0.0
        sim.step_seconds = 0.0
        if worker is not None:
            worker.poll()
        frames, seconds = render_stats()
        for i, cam in enumerate(rig.cameras):
            n = frames[i] - last_frames[i]
            hb.metrics[f"render_ms_{cam.name}"] = 1e3 * (seconds[i] - last_seconds[i]) / n if n else 0.0
            hb.metrics[f"fps_{cam.name}"] = float(n)
            hb.counters[f"frames_{cam.name}"] = frames[i]
        last_frames, last_seconds = frames, seconds
        hb.counters["frames_dropped"] = worker.dropped if worker is not None else 0
        hb.dropped = hb.counters["frames_dropped"]
        hb.counters["overruns"] = sim.pacer.overruns
        hb.counters["physics_steps"] = sim.pacer.steps
        hb.counters["truth"] = sim.truth_seq
        hb.counters.update(mbus.counters())
        hb.errors = sum(v for k, v in mbus.counters().items() if "malformed" in k or "errors" in k)
        hb.message = mbus.last_error
        hb.publish()

    lag_channel = config.channel("sim_lag")

    def publish_lag() -> None:
        m = rigtypes.sim_lag_t()
        m.utime, m.seq, m.sim_time = int(time.time() * 1e6), sim.pacer.overruns - 1, sim.sim_time
        m.lag_s, m.overruns = sim.pacer.last_overrun_lag, sim.pacer.overruns
        lc.publish(lag_channel, m.encode())
        hb.tx += 1

    lc_fd = lc.fileno()
    gc.collect()
    gc.freeze()        # the world, models and modules live to the end: no full collection scans them
    # Start-up done: FIFO from here, below the bridge. The same loop at the modules' own
    # priority, above the bridge, let joint 2 of vertical2 run up to 3° past the bridge's
    # torque-mode wall in test_torque_limit (2 of 6 runs; 0 of 6 below it).
    realtime.enter(PROGRAM)
    can_fd = mbus.fileno()
    if can_fd is None:         # no descriptor to wait on: the bus gets its own thread (it raises itself)
        # it must get the GIL within a fraction of a millisecond while the physics runs
        sys.setswitchinterval(0.0005)
        mbus.start()
    waited_on = [lc_fd] if can_fd is None else [lc_fd, can_fd]
    start = time.monotonic()
    sim.pacer.start(start)
    last_status = start - hb.period
    failure = None
    hb.state = rigtypes.process_status_t.RUNNING
    try:
        while not stop.requested:
            wall = time.monotonic()
            if args.duration is not None and wall - start >= args.duration:
                break
            overruns = sim.pacer.overruns
            n = sim.pacer.steps_due(wall)
            if sim.pacer.overruns != overruns:
                publish_lag()
            for _ in range(n):
                sim.step()
                if can_fd is not None:
                    mbus.serve()       # a batch of steps must not keep the modules deaf
            due = sim.due_cameras()
            if due:
                utime = epoch_utime(sim.sim_time)
                if worker is not None:
                    try:
                        worker.submit(sim.snapshot(due, utime))
                    except RuntimeError as exc:
                        failure = str(exc)
                        break
                else:
                    for i in due:
                        lc.publish(rig.cameras[i].channel, sim.render(i, utime).encode())
                hb.tx += len(due)
                if truth_camera in due:
                    lc.publish(truth_channel, sim.truth(utime).encode())
                    hb.tx += 1
            if wall - last_status >= hb.period:
                last_status = wall
                publish_status(wall)
            wake = sim.pacer.next_step_wall()
            if can_fd is not None:
                mbus.serve()
                wake = min(wake, mbus.next_send_time())
            asked = max(0.0, wake - time.monotonic())
            readable, _, _ = select.select(waited_on, [], [], asked)
            if can_fd is not None:
                mbus.serve(slept=asked)
            if lc_fd in readable:
                lc.handle_timeout(0)
    finally:
        hb.state = rigtypes.process_status_t.FAILED if failure else rigtypes.process_status_t.STOPPING
        hb.message = failure or (f"stopped by signal {stop.signal}" if stop.signal else "stopped")
        hb.publish()
        mbus.stop()
        bus.shutdown()
        if worker is not None:
            worker.stop()
        sim.close()
    if failure:
        fail(failure, 5)
    return 0


if __name__ == "__main__":
    sys.exit(main())
