"""The socket under a python-can udp_multicast bus, borrowed to set options
python-can has no parameter for.

`BusABC.fileno()` is public and udp_multicast's is its socket's descriptor:
a socket object is wrapped around it only for the `with` block and
detached again (it must not close the bus's descriptor)."""
from __future__ import annotations

import socket
from contextlib import contextmanager

import can
from can.interfaces.udp_multicast import UdpMulticastBus


@contextmanager
def bus_socket(bus: can.BusABC):
    """The bus's socket, or None for any other interface (their buffers and
    filters are the driver's)."""
    fd = bus.fileno() if isinstance(bus, UdpMulticastBus) else -1
    if fd < 0:
        yield None
        return
    sock = socket.socket(fileno=fd)
    try:
        yield sock
    finally:
        sock.detach()
