// The target LED hidden in one camera for a moment (the arm passing between
// that camera and the LED): servo on where that camera last saw it.
//
// Without it the controller holds on every such frame, the arm stops, and an
// arm that stopped in front of the LED keeps it hidden: positioning waited
// out its 30 s there (issue 13: 10 % LCM loss, the target hidden from the
// right camera 69 px before the goal). The end effector's LED is never
// remembered: the error must be measured, only the goal may be recalled.
#pragma once

#include <array>
#include <cstdint>

#include "rig/vision_features_t.hpp"

namespace ctrl {

class TargetMemory {
 public:
  explicit TargetMemory(double memory_s) : memory_us_(static_cast<std::int64_t>(memory_s * 1e6)) {}
  // A paired stereo set with the end effector found in both cameras and the
  // target in one: the other camera's target filled in from its last sighting
  // if that is at most memory_s older than this image. Returns the number of
  // cameras filled (0: f unchanged).
  int fill(rig::vision_features_t& f);
  void forget() { seen_utime_ = {kNever, kNever}; }

 private:
  static constexpr std::int64_t kNever = INT64_MIN;
  std::int64_t memory_us_;
  std::array<std::int64_t, 2> seen_utime_{kNever, kNever};
  std::array<std::array<double, 2>, 2> seen_{};
};

}  // namespace ctrl
