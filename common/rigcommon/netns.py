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


def isolation_problem() -> str | None:
    """None when multicast cannot leave this machine, else why not."""
    if os.environ.get("RIG_NETNS") == "host":
        return None
    others = [name for name in interfaces() if name != "lo"]
    if others:
        return f"this network namespace has interfaces besides loopback: {', '.join(others)}"
    return None


def require_isolated(program: str) -> None:
    """Exit with a clear message unless isolated (call before opening a bus)."""
    problem = isolation_problem()
    if problem:
        print(f"{program}: refusing to open LCM/CAN multicast: {problem}; {HOW_TO}.",
              file=sys.stderr)
        raise SystemExit(3)
