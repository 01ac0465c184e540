#include "vision_proc/status_report.hpp"

#include <unistd.h>

namespace vision {

rig::process_status_t make_status(const Tracker& tracker, const TimingWindow& window, double period_s,
                                  std::int8_t state, const std::string& message) {
  const TrackerCounters& c = tracker.counters();
  rig::process_status_t s{};
  s.name = "vision_proc";
  s.pid = static_cast<std::int32_t>(getpid());
  s.state = state;
  s.message = message;
  for (int i = 0; i < tracker.n_cameras(); ++i) s.rx += c.frames[i];
  s.tx = c.published;
  s.dropped = c.seq_gaps + c.unpaired_frames;
  s.errors = c.bad_images;
  auto counter = [&](const std::string& name, std::int64_t v) {
    s.counter_name.push_back(name);
    s.counter_value.push_back(v);
  };
  for (int i = 0; i < tracker.n_cameras(); ++i) counter("frames_" + tracker.cameras()[i].name, c.frames[i]);
  counter("bad_images", c.bad_images);
  counter("pairing_failures", c.unpaired_frames);
  counter("seq_gaps", c.seq_gaps);
  const auto& classes = tracker.config().detector.classes;
  for (std::size_t k = 0; k < classes.size(); ++k)
    for (int r = 0; r < kReasonCount; ++r)
      if (c.reasons[k][r] > 0) counter(classes[k].name + "_" + reason_name(static_cast<Reason>(r)), c.reasons[k][r]);
  s.n_counters = static_cast<std::int16_t>(s.counter_name.size());
  s.metric_name = {"processing_mean_us", "processing_max_us", "features_hz"};
  s.metric_value = {window.mean_us(), window.max_us, period_s > 0 ? window.count / period_s : 0.0};
  s.n_metrics = static_cast<std::int16_t>(s.metric_name.size());
  return s;
}

}  // namespace vision
