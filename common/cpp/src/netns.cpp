#include "rig_common/netns.hpp"

#include <cstdlib>
#include <fstream>
#include <iostream>
#include <sstream>

namespace rig {

std::vector<std::string> network_interfaces(const std::string& proc_net_dev) {
  std::ifstream in(proc_net_dev);
  std::vector<std::string> names;
  std::string line;
  for (int n = 0; std::getline(in, line); ++n) {
    const auto colon = line.find(':');
    if (n < 2 || colon == std::string::npos) continue;
    const auto first = line.find_first_not_of(' ');
    names.push_back(line.substr(first, colon - first));
  }
  return names;
}

bool has_default_route(const std::string& proc_net_route) {
  std::ifstream in(proc_net_route);
  std::string line;
  for (int n = 0; std::getline(in, line); ++n) {
    std::istringstream fields(line);
    std::string iface, destination;
    if (n > 0 && fields >> iface >> destination && destination == "00000000") return true;
  }
  return false;
}

// See rigcommon/netns.py: RIG_NETNS=distributed also allows the rig's own
// veth ends (rig-*) of `rig run-distributed`, without a default route.
std::string isolation_problem() {
  const char* netns = std::getenv("RIG_NETNS");
  const std::string mode = netns ? netns : "";
  if (mode == "host") return "";
  const bool distributed = mode == "distributed";
  std::string others;
  for (const auto& name : network_interfaces())
    if (name != "lo" && !(distributed && name.rfind("rig-", 0) == 0)) others += (others.empty() ? "" : ", ") + name;
  if (!others.empty()) return "this network namespace has interfaces besides loopback: " + others;
  if (distributed && has_default_route()) return "RIG_NETNS=distributed but this namespace has a default route";
  return "";
}

void require_isolated(const std::string& program) {
  const std::string problem = isolation_problem();
  if (problem.empty()) return;
  std::cerr << program << ": refusing to open LCM/CAN multicast: " << problem
            << "; run it through tools/isolate (e.g. `tools/isolate build/...`), or `make run`/"
               "`make test`, which do; set RIG_NETNS=host only on a dedicated lab network, on purpose.\n";
  std::exit(3);
}

}  // namespace rig
