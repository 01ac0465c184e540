"""The transport guard: refuse to open LCM udpm or a udp_multicast CAN bus
outside a private, loopback-only network namespace (see tools/isolate)."""
from __future__ import annotations

import os
import sys

HOW_TO = ("run it through tools/isolate (e.g. `tools/isolate .venv/bin/rig ...`), "
          "or `make run`/`make test`, which do; set RIG_NETNS=host only on a "
          "dedicated lab network, on purpose")


class NotIsolatedError(RuntimeError):
    pass


def interfaces(proc_net_dev: str = "/proc/self/net/dev") -> list[str]:
    """Network interfaces of this process's namespace (not /sys, which shows
    the namespace that mounted it)."""
    with open(proc_net_dev) as f:
        return [line.split(":", 1)[0].strip() for line in f.readlines()[2:] if ":" in line]


def has_default_route(proc_net_route: str = "/proc/self/net/route") -> bool:
    with open(proc_net_route) as f:
        return any(line.split()[1] == "00000000" for line in f.readlines()[1:] if line.strip())


def isolation_problem() -> str | None:
    """None when multicast cannot leave this machine, else why not.

    RIG_NETNS=distributed (set by `rig run-distributed` for its "hosts"):
    interfaces named rig-* (veth ends on the rig's own bridge, inside a
    loopback-only parent namespace) are allowed too, as long as there is no
    default route."""
    mode = os.environ.get("RIG_NETNS")
    if mode == "host":
        return None
    allowed = (lambda name: name == "lo" or name.startswith("rig-")) if mode == "distributed" else (
        lambda name: name == "lo")
    others = [name for name in interfaces() if not allowed(name)]
    if others:
        return f"this network namespace has interfaces besides loopback: {', '.join(others)}"
    if mode == "distributed" and has_default_route():
        return "RIG_NETNS=distributed but this namespace has a default route"
    return None


def require_isolated(program: str) -> None:
    """Exit with a clear message unless isolated (call before opening a bus)."""
    problem = isolation_problem()
    if problem:
        print(f"{program}: refusing to open LCM/CAN multicast: {problem}; {HOW_TO}.",
              file=sys.stderr)
        raise SystemExit(3)
