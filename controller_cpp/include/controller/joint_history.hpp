// The last ARM_STATUS joint vectors with their utimes, so that a measurement
// taken at an image's time can be paired with the joints at that time (the
// features arrive ≈ 40 ms after their images; the joints of "now" would pair
// an image with where the arm went since).
#pragma once

#include <array>
#include <cstdint>
#include <optional>

#include "controller/ksom.hpp"

namespace ctrl {

class JointHistory {
 public:
  static constexpr int kCapacity = 64;   // 0.64 s of ARM_STATUS at 100 Hz

  void add(std::int64_t utime, const Vec6& q);
  // Joints at `utime`, linear between the two statuses around it; none outside the history
  // (older than its oldest status or newer than its newest: never extrapolated).
  std::optional<Vec6> at(std::int64_t utime) const;
  void clear() { count_ = 0; }

 private:
  std::array<std::int64_t, kCapacity> utime_{};
  std::array<Vec6, kCapacity> q_{};
  int next_ = 0, count_ = 0;
};

}  // namespace ctrl
