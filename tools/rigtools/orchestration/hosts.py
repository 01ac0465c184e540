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
from pathlib import Path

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
    relays: dict[str, subprocess.Popen] = field(default_factory=dict)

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
        inject it (this kernel has no sch_netem)."""
        per_mille = round(1000 * fraction)
        for name in self.holders:
            for rule in ("add table inet rig_link",
                         "add chain inet rig_link incoming { type filter hook input priority 0 ; }",
                         # a host's own multicast comes back on rig-eth0 too: only other hosts' packets are lost
                         f"add rule inet rig_link incoming iifname {INSIDE} ip saddr != {self.address(name)} "
                         f"numgen random mod 1000 lt {per_mille} drop"):
                sh(*self.enter(name, "nft", *rule.split()))

    def delay_incoming(self, delay_s: float, jitter_s: float, lcm_group: str, stats_dir=None) -> None:
        """Every host receives the others' LCM traffic `delay_s` ± `jitter_s` late
        (uniform, order kept): nftables drops it at the input hook and a
        rigtools.orchestration.delay_relay in the host delivers it again after the delay
        (this kernel has no sch_netem). The links' MTU goes to 65535 so that an
        LCM datagram is one frame for the relay."""
        import sys

        from rigcommon import realtime
        for name in self.holders:
            sh("ip", "link", "set", f"rig-{name}", "mtu", "65535")
            sh(*self.enter(name, "ip", "link", "set", INSIDE, "mtu", "65535"))
            for rule in ("add table inet rig_delay",
                         "add chain inet rig_delay incoming { type filter hook input priority 0 ; }",
                         f"add rule inet rig_delay incoming iifname {INSIDE} ip saddr != {self.address(name)} "
                         f"ip daddr {lcm_group} drop"):
                sh(*self.enter(name, "nft", *rule.split()))
            argv = [sys.executable, "-m", "rigtools.orchestration.delay_relay", "--iface", INSIDE, "--own", self.address(name),
                    "--group", lcm_group, "--delay-ms", str(1e3 * delay_s), "--jitter-ms", str(1e3 * jitter_s),
                    "--seed", str(self.names.index(name))]
            if stats_dir is not None:
                argv += ["--stats", str(Path(stats_dir) / f"delay-{name}.json")]
            # the relay is the network: it runs above every process of the rig
            argv = realtime.command("delay_relay", argv, realtime.available()[0])
            self.relays[name] = subprocess.Popen(self.enter(name, *argv))

    def address(self, name: str) -> str:
        return f"{SUBNET}.{self.names.index(name) + 1}"

    def enter(self, name: str, *argv: str) -> list[str]:
        """argv that runs `argv` inside host `name`."""
        return ["nsenter", f"--net=/proc/{self.holders[name].pid}/ns/net", "--", *argv]

    def close(self) -> None:
        for relay in self.relays.values():
            relay.terminate()
            try:
                relay.wait(timeout=5)
            except subprocess.TimeoutExpired:
                relay.kill()
                relay.wait()
        self.relays.clear()
        # Deleting the outside end removes the pair at once (a dying namespace
        # would release its end only later, asynchronously).
        for name, holder in self.holders.items():
            subprocess.run(["ip", "link", "del", f"rig-{name}"], capture_output=True)
            holder.kill()
            holder.wait()
        self.holders.clear()
        subprocess.run(["ip", "link", "del", BRIDGE], capture_output=True)
