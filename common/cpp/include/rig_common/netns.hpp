// The transport guard: refuse to open LCM udpm outside a private,
// loopback-only network namespace (see tools/isolate, rigcommon/netns.py).
#pragma once

#include <string>
#include <vector>

namespace rig {

// Interfaces of this process's namespace, from /proc/self/net/dev.
std::vector<std::string> network_interfaces(const std::string& proc_net_dev = "/proc/self/net/dev");
// Whether /proc/self/net/route has a default route.
bool has_default_route(const std::string& proc_net_route = "/proc/self/net/route");
// Empty when multicast cannot leave the machine (or RIG_NETNS=host), else why not.
std::string isolation_problem();
// Prints a clear message and exits with status 3 unless isolated.
void require_isolated(const std::string& program);

}  // namespace rig
