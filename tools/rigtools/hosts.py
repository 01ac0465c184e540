"""Network namespaces as "hosts" on one bridge, for running the rig as a
distributed system (DESIGN.md §2).

Built inside the loopback-only namespace of tools/isolate: each host is a
network namespace held open by a `sleep` process, joined to the bridge
`rig-br0` by a veth pair (`rig-<host>` on the bridge side, `rig-eth0` inside),
address 10.77.0.<n>/24, no default route, multicast routed to the bridge.
Nothing outside the parent namespace is reachable, and everything vanishes
with it; `Hosts.close()` also removes the holders and links at once.
"""
from __future__ import annotations

import os
import subprocess
from dataclasses import dataclass, field

from rigcommon.netns import isolation_problem

BRIDGE = "rig-br0"
INSIDE = "rig-eth0"
SUBNET = "10.77.0"
CAN_GROUP = "239.74.163.2"      # python-can udp_multicast: kept on the robot host's loopback


def sh(*argv: str) -> None:
    proc = subprocess.run(list(argv), capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)}: {proc.stderr.strip()}")


@dataclass
class Hosts:
    names: tuple[str, ...]
    local_can: tuple[str, ...] = ("robot",)
    holders: dict[str, subprocess.Popen] = field(default_factory=dict)

    def __enter__(self) -> "Hosts":
        problem = isolation_problem()
        if problem or os.environ.get("RIG_NETNS"):
            raise RuntimeError("hosts are built only inside tools/isolate's loopback-only namespace"
                               + (f" ({problem})" if problem else ""))
        try:
            self._build()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *_exc) -> None:
        self.close()

    def _build(self) -> None:
        sh("ip", "link", "add", BRIDGE, "type", "bridge")
        sh("ip", "link", "set", BRIDGE, "up")
        for n, name in enumerate(self.names, start=1):
            holder = subprocess.Popen(["unshare", "-n", "--", "sleep", "infinity"])
            self.holders[name] = holder
            self._wait_for_namespace(holder.pid)
            outside = f"rig-{name}"
            sh("ip", "link", "add", outside, "type", "veth", "peer", "name", INSIDE, "netns", str(holder.pid))
            sh("ip", "link", "set", outside, "master", BRIDGE)
            sh("ip", "link", "set", outside, "up")
            inside = self.enter(name, "bash", "-c", " && ".join([
                "ip link set lo up", "ip link set lo multicast on",
                f"ip addr add {SUBNET}.{n}/24 dev {INSIDE}", f"ip link set {INSIDE} up",
                f"ip route add 224.0.0.0/4 dev {INSIDE}",
                *([f"ip route add {CAN_GROUP}/32 dev lo"] if name in self.local_can else [])]))
            sh(*inside)

    @staticmethod
    def _wait_for_namespace(pid: int) -> None:
        parent = os.readlink("/proc/self/ns/net")
        for _ in range(200):
            try:
                if os.readlink(f"/proc/{pid}/ns/net") != parent:
                    return
            except FileNotFoundError:
                pass
            subprocess.run(["sleep", "0.01"])
        raise RuntimeError(f"namespace holder {pid} did not start")

    def drop_incoming(self, fraction: float) -> None:
        """Every host drops this fraction of the packets it receives from the
        bridge (nftables `numgen random`): loss on each link, as netem would
        inject it (this kernel has no sch_netem, so no delay)."""
        per_mille = round(1000 * fraction)
        for name in self.holders:
            for rule in ("add table inet rig_link",
                         "add chain inet rig_link incoming { type filter hook input priority 0 ; }",
                         # a host's own multicast comes back on rig-eth0 too: only other hosts' packets are lost
                         f"add rule inet rig_link incoming iifname {INSIDE} ip saddr != {self.address(name)} "
                         f"numgen random mod 1000 lt {per_mille} drop"):
                sh(*self.enter(name, "nft", *rule.split()))

    def address(self, name: str) -> str:
        return f"{SUBNET}.{self.names.index(name) + 1}"

    def enter(self, name: str, *argv: str) -> list[str]:
        """argv that runs `argv` inside host `name`."""
        return ["nsenter", f"--net=/proc/{self.holders[name].pid}/ns/net", "--", *argv]

    def close(self) -> None:
        # Deleting the outside end removes the pair at once (a dying namespace
        # would release its end only later, asynchronously).
        for name, holder in self.holders.items():
            subprocess.run(["ip", "link", "del", f"rig-{name}"], capture_output=True)
            holder.kill()
            holder.wait()
        self.holders.clear()
        subprocess.run(["ip", "link", "del", BRIDGE], capture_output=True)
