// The target LED hidden in one camera for a moment (the arm passing between
// that camera and the LED): servo on where that camera last saw it.
//
// Without it the controller holds on every such frame, the arm stops, and an
// arm that stopped in front of the LED keeps it hidden: positioning waited
// out its 30 s there (issue 13: 10 % LCM loss, the target hidden from the
// right camera 69 px before the goal). The end effector's LED is never
// remembered: the error must be measured, only the goal may be recalled.
//
// Only the goal the hidden camera saw may be recalled: when the target the
// other camera sees has moved more than max_shift_px since the two last saw it
// together, the goal changed (a new set point) and the old sighting is stale.
// Recalling it anyway mixed two goals (make reproduce, rpos3: the new start hid
// from the left camera behind the arm, the old goal's left coordinates and the
// new goal's right ones drove the tip to y = 0.94 m, 0.14 m out of the workspace).
#pragma once

#include <array>
#include <cstdint>

#include "rig/vision_features_t.hpp"

namespace ctrl {

class TargetMemory {
 public:
  TargetMemory(double memory_s, double max_shift_px)
      : memory_us_(static_cast<std::int64_t>(memory_s * 1e6)), max_shift_px_(max_shift_px) {}
  // A paired stereo set with the end effector found in both cameras and the
  // target in one: the other camera's target filled in from its last sighting
  // if that is at most memory_s older than this image and the visible target
  // is within max_shift_px of where it was at that sighting. Returns the
  // number of cameras filled (0: f unchanged).
  int fill(rig::vision_features_t& f);
  void forget() {
    seen_utime_ = {kNever, kNever};
    partner_known_ = {false, false};
  }

 private:
  static constexpr std::int64_t kNever = INT64_MIN;
  std::int64_t memory_us_;
  double max_shift_px_;
  std::array<std::int64_t, 2> seen_utime_{kNever, kNever};
  std::array<std::array<double, 2>, 2> seen_{};
  // partner_[c]: where the other camera saw the target in the frame camera c last saw it
  std::array<std::array<double, 2>, 2> partner_{};
  std::array<bool, 2> partner_known_{false, false};
};

}  // namespace ctrl
