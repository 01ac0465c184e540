// Transport smoke-test peer for tests/test_transport_smoke.py:
//   lcm_smoke publish-status N     publish N process_status_t at 20 Hz on PROCESS_STATUS
//   lcm_smoke receive-command S    print the first joint_command_t on ARM_COMMAND (S s timeout)
#include <lcm/lcm-cpp.hpp>
#include <poll.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <string>
#include <thread>

#include "rig/joint_command_t.hpp"
#include "rig/process_status_t.hpp"
#include "rig_common/config.hpp"
#include "rig_common/netns.hpp"

int main(int argc, char** argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: lcm_smoke publish-status N | receive-command TIMEOUT_S\n");
    return 2;
  }
  rig::require_isolated("lcm_smoke");
  lcm::LCM lc(rig::lcm_url());
  if (!lc.good()) {
    std::fprintf(stderr, "lcm_smoke: cannot open LCM at %s\n", rig::lcm_url().c_str());
    return 1;
  }
  const std::string mode = argv[1];
  if (mode == "publish-status") {
    const int n = std::stoi(argv[2]);
    for (int i = 0; i < n; ++i) {
      rig::process_status_t msg{};
      msg.utime = 1000000 + i;
      msg.seq = i;
      msg.name = "lcm_smoke";
      msg.pid = getpid();
      msg.state = rig::process_status_t::RUNNING;
      msg.message = "from C++";
      msg.rx = 7;
      msg.tx = i + 1;
      msg.n_counters = 1;
      msg.counter_name = {"published"};
      msg.counter_value = {i + 1};
      msg.n_metrics = 1;
      msg.metric_name = {"pi"};
      msg.metric_value = {3.141592653589793};
      lc.publish(rig::channel("process_status"), &msg);
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return 0;
  }
  if (mode == "receive-command") {
    bool got = false;
    struct Handler {
      bool* got;
      void on(const lcm::ReceiveBuffer*, const std::string&, const rig::joint_command_t* m) {
        std::printf("{\"seq\": %lld, \"session\": %lld, \"mode\": %d, \"value\": [",
                    static_cast<long long>(m->seq), static_cast<long long>(m->session), m->mode);
        for (int i = 0; i < m->n; ++i) std::printf("%s%.17g", i ? ", " : "", m->value[i]);
        std::printf("]}\n");
        std::fflush(stdout);
        *got = true;
      }
    } handler{&got};
    lc.subscribe(rig::channel("command"), &Handler::on, &handler);
    std::printf("ready\n");
    std::fflush(stdout);
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(std::stoi(argv[2]));
    while (!got && std::chrono::steady_clock::now() < deadline) {
      pollfd pfd{lc.getFileno(), POLLIN, 0};
      if (poll(&pfd, 1, 100) > 0) lc.handle();
    }
    return got ? 0 : 1;
  }
  std::fprintf(stderr, "lcm_smoke: unknown mode %s\n", mode.c_str());
  return 2;
}
