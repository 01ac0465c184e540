"""Opening a python-can bus the same way in every process of the rig.

Interface, channel and bitrate come from flags, else python-can's own
configuration (CAN_INTERFACE/CAN_CHANNEL/CAN_BITRATE, can.rc), else
config/transport.yaml. A udp_multicast bus gets a 4 MiB receive buffer
(python-can has no option for it; without it a fast burst loses a third
of its frames, see ENVIRONMENT-NOTES.md) and needs the private namespace;
given `own_ids`, the ids this process sends, it also gets a kernel filter
that drops their echoes (powercube.echo_filter), as SocketCAN would.
`frame_bits` is a frame's time on the wire, for bandwidth models.
"""
from __future__ import annotations

import os
import socket

import can

from powercube import echo_filter
from powercube.udp_socket import bus_socket
from rigcommon import config
from rigcommon.netns import require_isolated

RECEIVE_BUFFER = 4 << 20
SO_RCVBUFFORCE = getattr(socket, "SO_RCVBUFFORCE", 33)


def bus_settings(interface: str | None = None, channel: str | None = None,
                 bitrate: int | None = None) -> dict:
    """Flags > python-can environment/can.rc > config/transport.yaml."""
    defaults = config.transport().get("can", {})
    try:
        from_can = can.util.load_config()
    except can.CanInterfaceNotImplementedError:
        from_can = {}
    chosen = {}
    for key, flag in (("interface", interface), ("channel", channel), ("bitrate", bitrate)):
        env = os.environ.get(f"CAN_{key.upper()}")
        value = flag if flag is not None else env if env is not None else from_can.get(key)
        chosen[key] = value if value is not None else defaults.get(key)
    if chosen["bitrate"] is not None:
        chosen["bitrate"] = int(chosen["bitrate"])
    return chosen


def open_bus(program: str, interface: str | None = None, channel: str | None = None,
             bitrate: int | None = None, own_ids=()) -> can.BusABC:
    s = bus_settings(interface, channel, bitrate)
    if s["interface"] == "udp_multicast":
        require_isolated(program)
    kwargs = {"interface": s["interface"], "channel": s["channel"]}
    if s["interface"] == "udp_multicast":
        kwargs["fd"] = False
    elif s["bitrate"]:
        kwargs["bitrate"] = s["bitrate"]
    bus = can.Bus(**kwargs)
    enlarge_receive_buffer(bus)
    if own_ids:
        echo_filter.attach(bus, own_ids)
    return bus


def enlarge_receive_buffer(bus, size: int = RECEIVE_BUFFER) -> int | None:
    """Set SO_RCVBUF of a udp_multicast bus's socket; returns the size the kernel
    took (None for any other interface: their buffers are the driver's)."""
    with bus_socket(bus) as sock:
        if sock is None:
            return None
        try:
            sock.setsockopt(socket.SOL_SOCKET, SO_RCVBUFFORCE, size)
        except OSError:  # not privileged: capped at net.core.rmem_max
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, size)
        return sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)


def frame_bits(dlc: int) -> int:
    """Worst-case bits of a standard (11-bit id) data frame on the wire, with
    stuffing and the 3-bit interframe space: 135 for 8 data bytes."""
    payload = 34 + 8 * dlc          # bits subject to stuffing
    return payload + (payload - 1) // 4 + 13
