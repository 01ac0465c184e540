// PROCESS_STATUS contents of vision_proc, built from the tracker's counters.
#pragma once

#include <cstdint>
#include <string>

#include "rig/process_status_t.hpp"
#include "vision_proc/tracker.hpp"

namespace vision {

// Processing time of published messages over one status period.
struct TimingWindow {
  std::int64_t count = 0;
  double sum_us = 0, max_us = 0;
  void add(double us) { ++count; sum_us += us; if (us > max_us) max_us = us; }
  double mean_us() const { return count ? sum_us / count : 0.0; }
};

rig::process_status_t make_status(const Tracker& tracker, const TimingWindow& window, double period_s,
                                  std::int8_t state, const std::string& message);

}  // namespace vision
