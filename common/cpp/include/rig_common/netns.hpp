// The transport guard: refuse to open LCM udpm outside a private,
// loopback-only network namespace (see tools/isolate, rigcommon/netns.py).
#pragma once

#include <string>
#include <vector>

namespace rig {

// Interfaces of this process's namespace, from /proc/self/net/dev.
std::vector<std::string> network_interfaces(const std::string& proc_net_dev = "/proc/self/net/dev");
// Empty when multicast cannot leave the machine (or RIG_NETNS=host), else why not.
std::string isolation_problem();
// Prints a clear message and exits with status 3 unless isolated.
void require_isolated(const std::string& program);

}  // namespace rig
