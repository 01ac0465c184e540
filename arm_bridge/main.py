"""arm_bridge: PowerCube modules on CAN ⇄ LCM, the safety boundary of the rig."""
from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading
import time

from rigcommon import config
from rigcommon.netns import require_isolated

PROG = "arm_bridge"


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog=PROG, description=__doc__ + (
        " Finds, resets, homes and checks the configured modules, then runs the control"
        " cycle (config/bridge.yaml). CAN settings: flags, else python-can's CAN_INTERFACE/"
        "CAN_CHANNEL/CAN_BITRATE or can.rc, else config/transport.yaml."))
    p.add_argument("--rig", default="powercube7", help="powercube7 | vertical2 (or a rig YAML path)")
    p.add_argument("--lcm-url", default=None, help="LCM URL (default: LCM_DEFAULT_URL, then config)")
    p.add_argument("--can-interface", default=None, help="python-can interface (udp_multicast, socketcan, pcan, ...)")
    p.add_argument("--can-channel", default=None, help="python-can channel (239.74.163.2, can0, PCAN_USBBUS1, ...)")
    p.add_argument("--can-bitrate", type=int, default=None, help="bit/s for real adapters (500000, 1000000)")
    p.add_argument("--can-log", default=None, metavar="FILE",
                   help="also write every CAN frame to FILE; format by suffix (.log candump, .asc, .blf, .csv, .trc)")
    p.add_argument("--request", choices=["reset", "halt"], default=None,
                   help="do not run a bridge: send RESET_FAULT or HALT to the running bridge and exit")
    p.add_argument("--reason", default="operator", help="reason logged with --request")
    p.add_argument("-v", "--verbose", action="store_true")
    return p.parse_args(argv)


def send_request(args, lc, rig_name: str) -> int:
    """Wait for one ARM_STATUS (for the session id), publish the request."""
    import rig
    status = []
    lc.subscribe(config.channel("status"), lambda _c, d: status.append(rig.joint_status_t.decode(d)))
    end = time.monotonic() + 3.0
    while not status and time.monotonic() < end:
        lc.handle_timeout(100)
    if not status:
        print(f"{PROG}: no ARM_STATUS within 3 s: is arm_bridge --rig {rig_name} running?", file=sys.stderr)
        return 4
    req = rig.bridge_request_t()
    req.utime = int(time.time() * 1e6)
    req.session = status[-1].session
    req.request = (rig.bridge_request_t.RESET_FAULT if args.request == "reset"
                   else rig.bridge_request_t.HALT)
    req.reason = args.reason
    lc.publish(config.channel("bridge_request"), req.encode())
    print(f"{PROG}: sent {args.request} to session {req.session} (state was "
          f"{status[-1].bridge_state}: {status[-1].message or 'ok'})")
    return 0


def open_can_log(path: str | None):
    if not path:
        return None
    import can
    return can.Logger(path)


def main(argv=None) -> int:
    args = parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format=f"{PROG}: %(levelname)s %(message)s")
    try:
        rig_cfg = config.load_rig(args.rig)
        from .safety import Settings
        settings = Settings.from_config(config.process_config("bridge", rig_cfg.name))
        url = config.lcm_url(args.lcm_url)
    except config.ConfigError as exc:
        print(f"{PROG}: bad config: {exc}", file=sys.stderr)
        return 2
    import lcm
    if url.startswith("udpm://"):
        require_isolated(PROG)
    try:
        lc = lcm.LCM(url)
    except (RuntimeError, OSError) as exc:
        print(f"{PROG}: cannot open LCM {url}: {exc}", file=sys.stderr)
        return 4
    if args.request:
        return send_request(args, lc, rig_cfg.name)

    import can
    from powercube import ids
    from powercube.canbus import bus_settings, open_bus

    from .bridge import Bridge
    from .driver import StartupError
    where = bus_settings(args.can_interface, args.can_channel, args.can_bitrate)
    try:
        bus = open_bus(PROG, args.can_interface, args.can_channel, args.can_bitrate, own_ids=ids.host_ids())
    except (can.CanError, OSError, ValueError, ImportError) as exc:
        print(f"{PROG}: cannot open CAN bus {where}: {exc}", file=sys.stderr)
        return 4
    from rigcommon import realtime
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    can_log = None
    try:
        can_log = open_can_log(args.can_log)
        bridge = Bridge(rig_cfg, settings, lc, bus, can_log=can_log)
        logging.getLogger(PROG).info("rig %s, session %d, CAN %s, LCM %s, %g Hz",
                                     rig_cfg.name, bridge.session, where, url, settings.cycle_hz)
        realtime.enter(PROG)   # imports done: homing and the cycle at FIFO, memory locked
        try:
            bridge.start()
        except StartupError as exc:
            print(f"{PROG}: startup failed: {exc}", file=sys.stderr)
            bridge.hb.state, bridge.hb.message = 3, str(exc)  # process_status_t.FAILED
            bridge.hb.publish()
            return 5
        if not stop.is_set():
            bridge.run(stop)
        return 0
    finally:
        if can_log is not None:
            can_log.stop()
        bus.shutdown()


if __name__ == "__main__":
    sys.exit(main())
